//! `lanecast simulate` then `lanecast preprocess`, as in the README.

use std::process::Command;

use lanecast_data::SampleCache;

#[test]
fn simulate_then_preprocess() {
    let dir = std::env::temp_dir().join(format!("lanecast-cli-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let exe = env!("CARGO_BIN_EXE_lanecast");
    let rec = dir.join("highd");
    let out = Command::new(exe)
        .args(["simulate", "--minutes", "0.5", "--seed", "3", "--lanes", "2", "--out"])
        .arg(&rec)
        .output()
        .expect("run simulate");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("vehicles") && stdout.contains("lane changes"), "{stdout}");

    let cache = dir.join("samples.bin");
    let out = Command::new(exe)
        .args(["preprocess", "--highd"])
        .arg(&rec)
        .arg("--out")
        .arg(&cache)
        .output()
        .expect("run preprocess");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("split: train") && stdout.contains("rows/s"), "{stdout}");
    let samples = SampleCache::read(&cache).expect("read cache");
    assert!(samples.header.count > 0);
    assert_eq!(samples.samples.len() as u64, samples.header.count);

    let both = Command::new(exe)
        .args(["preprocess", "--highd", "a", "--ngsim", "b", "--out", "c"])
        .output()
        .expect("run");
    assert!(!both.status.success());
}
