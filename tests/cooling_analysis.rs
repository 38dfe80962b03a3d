//! `galforge analyze cooling`: the committed primordial table against the Wiersma et al. (2009)
//! and Sutherland & Dopita (1993) curves in tables/sources, as one JSON object and a PNG.

mod common;

use common::*;

#[test]
fn analyze_cooling_json_and_plot() {
    let dir = scratch();
    let png = dir.path().join("cooling.png");
    let out = galforge_ok(&["analyze", "cooling", "--json", "--plot", s(&png)]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    assert_eq!(v["kind"], "cooling");
    for key in ["table", "w09_file", "sd93_file", "peaks", "peak_ratios", "ratios", "max_deviation", "note"] {
        assert!(v.get(key).is_some(), "JSON has no `{key}`: {v}");
    }
    for curve in ["ours", "w09", "sd93", "sd93_he_scaled"] {
        for peak in ["h", "he_plus"] {
            let p = &v["peaks"][curve][peak];
            assert!(p["t"].as_f64().is_some() && p["lambda"].as_f64().is_some(), "{curve} {peak}: {p}");
        }
    }
    let rows = v["ratios"].as_array().unwrap();
    assert_eq!(rows.len(), 21);
    assert_eq!(rows[0]["log_t"], 4.0);
    assert_eq!(rows[20]["log_t"], 8.0);
    assert!(rows.iter().all(|r| r["ours_over_w09"].as_f64().is_some() && r["ours_over_sd93"].as_f64().is_some()));
    let d = v["max_deviation"]["w09"]["max"].as_f64().unwrap();
    assert!(d > 0.0 && d < 1.0, "{d}");
    let bytes = std::fs::read(&png).expect("PNG written");
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    // a missing table is one line on stderr and exit code 2
    let out = galforge(&["analyze", "cooling", "--table", s(&dir.path().join("none.hdf5"))]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("none.hdf5") && err.trim().lines().count() == 1, "{err}");
}
