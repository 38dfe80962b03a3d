//! Tree gravity against its exact twin, direct summation, on a Hernquist sphere of 2e4
//! particles (`galforge bench gravity`): the 99th-percentile relative force error is at most
//! 5e-3 at the default setting and 1e-4 at a tight one, and falls steadily as the criterion
//! tightens.

mod common;
use common::*;

fn bench(extra: &[&str]) -> serde_json::Value {
    let mut args = vec!["bench", "gravity", "--n", "20000", "--json"];
    args.extend_from_slice(extra);
    let o = galforge_ok(&args);
    let text = String::from_utf8(o.stdout).unwrap();
    assert_eq!(text.trim().lines().count(), 1, "one JSON object");
    serde_json::from_str(&text).unwrap()
}

#[test]
fn default_and_tight_accuracy() {
    let d = bench(&[]);
    let p99 = d["rel_error_p99"].as_f64().unwrap();
    println!("default: p99 {p99:.2e}, {} interactions per particle", d["interactions_per_particle"]);
    assert!(p99 <= 5e-3, "default p99 relative force error {p99:.2e} > 5e-3");
    assert_eq!(d["n_checked"].as_u64().unwrap(), 1000);
    let t = bench(&["--error-tolerance", "1e-4"]);
    let p99t = t["rel_error_p99"].as_f64().unwrap();
    println!("tight: p99 {p99t:.2e}");
    assert!(p99t <= 1e-4, "tight p99 {p99t:.2e} > 1e-4");
}

#[test]
fn error_falls_as_the_criterion_tightens() {
    let alphas = ["0.02", "0.005", "0.001", "0.0002"];
    let mut last = f64::INFINITY;
    for a in alphas {
        let d = bench(&["--error-tolerance", a, "--check", "500"]);
        let p99 = d["rel_error_p99"].as_f64().unwrap();
        println!("alpha {a}: p99 {p99:.2e}");
        assert!(p99 < 0.8 * last, "alpha {a}: p99 {p99:.2e} did not fall below {last:.2e}");
        last = p99;
    }
    // and per-particle walks (no grouping) meet the default target too
    let d = bench(&["--group-size", "0"]);
    assert!(d["rel_error_p99"].as_f64().unwrap() <= 5e-3);
    // the geometric criterion converges as well
    let mut last = f64::INFINITY;
    for theta in ["0.9", "0.6", "0.3"] {
        let d = bench(&["--theta", theta, "--check", "500"]);
        let p99 = d["first_walk_rel_error_p99"].as_f64().unwrap();
        assert!(p99 < last, "theta {theta}: {p99:.2e}");
        last = p99;
    }
}
