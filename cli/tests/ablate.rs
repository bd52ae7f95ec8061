//! `lanecast ablate` as a short smoke run: simulate, preprocess, train the four variants of
//! Table III for one epoch on a handful of samples, and read back the table it writes.
#![allow(clippy::unwrap_used)]

mod common;
use common::lanecast;

#[test]
fn ablate_trains_every_variant_on_the_same_data_and_tabulates_them() {
    let dir = std::env::temp_dir().join(format!("lanecast-ablate-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    lanecast(["simulate", "--out", "rec", "--minutes", "0.5", "--seed", "3"], Some(&dir));
    lanecast(["preprocess", "--highd", "rec", "--out", "cache.bin"], Some(&dir));
    let stdout = lanecast(
        ["ablate", "--cache", "cache.bin", "--out", "ab", "--epochs", "1", "--mse-epochs", "0"]
            .into_iter()
            .chain(["--max-samples", "48", "--batch", "24", "--seed", "5"])
            .collect::<Vec<_>>(),
        Some(&dir),
    );
    let table = std::fs::read_to_string(dir.join("ab/ablation.md")).unwrap();
    assert!(stdout.contains(&table), "the printed table is the written one");
    let header = table.lines().next().unwrap();
    for variant in ["GIMTP w/o DGCN", "GIMTP w/o FG", "GIMTP w/o FF", "GIMTP |", "constant velocity"] {
        assert!(header.contains(variant), "{header}");
    }
    assert_eq!(table.lines().filter(|l| l.starts_with("| RMSE ")).count(), 5, "{table}");

    let rows: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("ab/ablation.json")).unwrap()).unwrap();
    let rows = rows.as_array().unwrap();
    assert_eq!(rows.len(), 4);
    let samples: Vec<u64> = rows.iter().map(|r| r["report"]["samples"].as_u64().unwrap()).collect();
    assert!(samples[0] > 0 && samples.iter().all(|&s| s == samples[0]), "same test samples: {samples:?}");
    let params: Vec<u64> = rows.iter().map(|r| r["parameters"].as_u64().unwrap()).collect();
    assert_ne!(params[0], params[3], "w/o DGCN has one support instead of 2K");
    for r in rows {
        let rmse = r["report"]["rmse_best_mode"].as_array().unwrap();
        assert!(rmse.iter().all(|v| v.as_f64().is_some_and(f64::is_finite)), "{r}");
        let tag = r["ablation"].as_str().unwrap();
        assert!(dir.join("ab").join(tag).join("best.safetensors").is_file(), "{tag}");
    }
    let _ = std::fs::remove_dir_all(dir);
}
