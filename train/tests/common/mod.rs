//! What the trainer's test files share: scratch directories and one simulated minute.
#![allow(dead_code)]

use std::path::PathBuf;

use lanecast_data::sim::{simulate, SimConfig};
use lanecast_data::{extract_samples, highd, Sample, SampleConfig};

/// An empty directory of this test process named after `name`.
pub fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("lanecast-train-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

/// Every sample of one simulated minute (seed 99, after a minute of warm-up), all splits.
pub fn simulated_minute(dir: &std::path::Path) -> Vec<Sample> {
    let sim = SimConfig { minutes: 1.0, seed: 99, warmup_s: 60.0, ..SimConfig::default() };
    simulate(&sim, dir, &mut |_, _| {}).expect("simulate");
    let cfg = SampleConfig::default();
    highd::read_dir(dir, cfg.dt).expect("read back").iter().flat_map(|r| extract_samples(r, &cfg)).collect()
}
