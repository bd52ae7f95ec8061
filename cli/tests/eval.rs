//! `lanecast eval`: one recording, and the suite over a simulated set plus a recorded
//! directory, as a table and as JSON.
#![allow(clippy::unwrap_used)]

use std::process::Command;

mod common;
use common::lanecast;

#[test]
fn eval_suite_runs_simulated_and_recorded_sets() {
    let dir = std::env::temp_dir().join(format!("lanecast-eval-test-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    lanecast(["simulate", "--out", "rec", "--minutes", "0.5", "--seed", "11"], Some(&dir));

    let table = lanecast(["eval", "--highd", "rec", "--split", "all"], Some(&dir));
    for line in [
        "GIMTP fused",
        "inside the 1-sigma ellipse",
        "precision/recall keep",
        "lane changes:",
        "horizon smoothness",
    ] {
        assert!(table.contains(line), "{line} missing:\n{table}");
    }

    let json = lanecast(
        ["eval", "--suite", "--sets", "sim-free", "--minutes", "0.5", "--highd", "rec", "--json"],
        Some(&dir),
    );
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    let sets = v["sets"].as_array().unwrap();
    let names: Vec<&str> = sets.iter().map(|s| s["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["sim-free", "highd-rec"]);
    for s in sets {
        let r = &s["report"];
        assert!(r["samples"].as_u64().unwrap() > 50, "{s}");
        for key in [
            "rmse_fused",
            "rmse_best_mode",
            "rmse_constant_velocity",
            "coverage_1sigma_at",
            "coverage_2sigma_at",
            "rmse_fused_longitudinal",
            "rmse_fused_lateral",
            "rmse_cv_longitudinal",
            "rmse_cv_lateral",
        ] {
            let row = r[key].as_array().unwrap();
            assert_eq!(row.len(), 5, "{key}");
            assert!(row.iter().all(|x| x.as_f64().is_some_and(f64::is_finite)), "{key}: {row:?}");
        }
        let at = |key: &str, h: usize| r[key][h].as_f64().unwrap();
        for h in 0..5 {
            for (total, along, across) in [
                ("rmse_fused", "rmse_fused_longitudinal", "rmse_fused_lateral"),
                ("rmse_constant_velocity", "rmse_cv_longitudinal", "rmse_cv_lateral"),
            ] {
                let split = at(along, h).hypot(at(across, h));
                assert!((split - at(total, h)).abs() < 1e-6 * at(total, h), "{total} at {h}: {split}");
            }
        }
        let (c1, c2) = (r["coverage_1sigma"].as_f64().unwrap(), r["coverage_2sigma"].as_f64().unwrap());
        assert!((0.0..=1.0).contains(&c1) && c1 <= c2 && c2 <= 1.0, "{c1} {c2}");
        assert_eq!(r["lateral"]["precision"].as_array().unwrap().len(), 3);
        assert!(r["lateral"]["ece"].as_f64().unwrap() >= 0.0);
        let lc = &r["lane_change"];
        assert!(lc["detected"].as_u64().unwrap() <= lc["events"].as_u64().unwrap(), "{lc}");
        assert!(r["smoothness"]["modes_jump_share"].as_f64().is_some());
    }

    let md =
        lanecast(["eval", "--suite", "--sets", "sim-free", "--minutes", "0.5", "--highd", "rec"], Some(&dir));
    let rows: Vec<&str> = md.lines().filter(|l| l.starts_with('|')).collect();
    assert_eq!(rows.len(), 4, "header, rule and two sets:\n{md}");
    let cells = |l: &str| l.matches('|').count();
    assert!(rows.iter().all(|l| cells(l) == cells(rows[0])), "every row has the header's cells:\n{md}");
    assert!(rows[0].contains("along / across the road"), "{}", rows[0]);

    let bad = Command::new(env!("CARGO_BIN_EXE_lanecast"))
        .args(["eval", "--suite", "--sets", "sim-nowhere"])
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("sim-free"), "the error lists the known sets");
    let _ = std::fs::remove_dir_all(&dir);
}
