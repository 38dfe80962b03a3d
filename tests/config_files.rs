//! Every file in configs/ is valid, and configs/example.toml lists every key at its default.

mod common;
use common::*;
use galforge::config::Config;

#[test]
fn example_toml_is_the_defaults() {
    let path = root().join("configs/example.toml");
    let cfg = Config::load(&path, &[]).unwrap();
    assert_eq!(cfg, Config::default(), "configs/example.toml drifted from the built-in defaults");
    // and it names every key: its table has exactly the keys of the serialised defaults
    let text = std::fs::read_to_string(&path).unwrap();
    let example: toml::Table = text.parse().unwrap();
    let defaults: toml::Table = Config::default().to_toml().parse().unwrap();
    for (section, keys) in &defaults {
        let ex =
            example.get(section).and_then(|v| v.as_table()).unwrap_or_else(|| panic!("example.toml lacks [{section}]"));
        for key in keys.as_table().unwrap().keys() {
            assert!(ex.contains_key(key), "example.toml lacks {section}.{key}");
        }
    }
}

#[test]
fn every_config_checks_and_smoke_runs() {
    let tmp = scratch();
    let ics = tmp.path().join("orbit.hdf5");
    orbit_ics(&ics, &["--n", "3"]);
    let mut n = 0;
    for entry in std::fs::read_dir(root().join("configs")).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().and_then(|e| e.to_str()) != Some("toml") {
            continue;
        }
        galforge_ok(&["check", s(&path)]);
        let out = tmp.path().join(path.file_stem().unwrap());
        // tiny overrides: a short run on small initial conditions
        let cfg = Config::load(&path, &[]).unwrap();
        let t_end = format!("time.t_end={}", cfg.time.t_begin + 5.0 * cfg.time.dt_max);
        galforge_ok(&[
            "run",
            s(&path),
            "--set",
            &format!("ics.file={}", s(&ics)),
            "--set",
            &format!("output.dir={}", s(&out)),
            "--set",
            &t_end,
        ]);
        assert!(
            out.join("snapshot_0000.hdf5").exists()
                && out.join("diagnostics.csv").exists()
                && out.join("used_config.toml").exists()
        );
        let used = Config::load(&out.join("used_config.toml"), &[]).unwrap();
        assert_eq!(used.ics.file, ics);
        n += 1;
    }
    assert!(n >= 2, "configs/ holds example.toml and kepler.toml at least");
}
