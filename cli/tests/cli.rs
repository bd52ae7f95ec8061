//! `lanecast simulate` then `lanecast preprocess`, as in the README.

use std::process::Command;

use lanecast_data::SampleCache;

mod common;
use common::lanecast;

#[test]
fn simulate_then_preprocess() {
    let dir = std::env::temp_dir().join(format!("lanecast-cli-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    let stdout = lanecast(
        ["simulate", "--minutes", "0.5", "--seed", "3", "--lanes", "2", "--out", "highd"],
        Some(&dir),
    );
    assert!(stdout.contains("vehicles") && stdout.contains("lane changes"), "{stdout}");

    let cache = dir.join("samples.bin");
    let stdout = lanecast(["preprocess", "--highd", "highd", "--out", "samples.bin"], Some(&dir));
    assert!(stdout.contains("split: train") && stdout.contains("rows/s"), "{stdout}");
    let samples = SampleCache::read(&cache).expect("read cache");
    assert!(samples.header.count > 0);
    assert_eq!(samples.samples.len() as u64, samples.header.count);

    let both = Command::new(env!("CARGO_BIN_EXE_lanecast"))
        .args(["preprocess", "--highd", "a", "--ngsim", "b", "--out", "c"])
        .output()
        .expect("run");
    assert!(!both.status.success());
}
