//! Preprocessing people can trust: a bad stride or an input without samples is an error and
//! leaves no cache; a corrupted or truncated cache is refused; the thread count changes nothing.

mod common;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use lanecast_data::preprocess::{preprocess, Options, Source};
use lanecast_data::sim::{simulate, Sensor, SimConfig};
use lanecast_data::{DataError, MappedCache, SampleCache, SampleConfig};

/// A short simulated recording with samples (the drone sensor, so it is cheap to read).
fn recording() -> &'static PathBuf {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = common::temp_dir("pre-rec");
        let cfg = SimConfig {
            minutes: 0.5,
            warmup_s: 30.0,
            seed: 5,
            sensor: Sensor::drone(),
            ..SimConfig::default()
        };
        simulate(&cfg, &dir, &mut |_, _| {}).expect("simulate");
        dir
    })
}

fn run(source: &Path, out: &Path, opts: &Options) -> Result<u64, DataError> {
    preprocess(&Source::Highd(source.to_path_buf()), out, opts, &mut |_, _| {}).map(|s| s.header.count)
}

fn partial(out: &Path) -> PathBuf {
    PathBuf::from(format!("{}.partial", out.display()))
}

#[test]
fn stride_zero_is_rejected() {
    let out = common::temp_dir("pre-stride").join("c.bin");
    let opts =
        Options { samples: SampleConfig { stride: 0, ..SampleConfig::default() }, ..Options::default() };
    let err = run(recording(), &out, &opts).expect_err("stride 0");
    assert!(err.to_string().contains("stride 0"), "{err}");
    assert!(!out.exists() && !partial(&out).exists());
}

#[test]
fn input_without_samples_is_an_error_and_leaves_no_cache() {
    // 5 s of traffic: no vehicle has 3 s of history and 5 s of future.
    let dir = common::temp_dir("pre-short");
    let cfg = SimConfig { minutes: 5.0 / 60.0, warmup_s: 30.0, seed: 5, ..SimConfig::default() };
    simulate(&cfg, &dir, &mut |_, _| {}).expect("simulate");
    let out = dir.join("c.bin");
    let err = run(&dir, &out, &Options::default()).expect_err("no samples");
    assert!(err.to_string().contains("no usable samples"), "{err}");
    assert!(err.to_string().contains(&dir.display().to_string()), "names the input: {err}");
    assert!(!out.exists() && !partial(&out).exists());
    // A directory without any recording is an error too.
    let empty = common::temp_dir("pre-empty");
    assert!(run(&empty, &empty.join("c.bin"), &Options::default()).is_err());
}

#[test]
fn corrupted_or_truncated_cache_is_refused() {
    let dir = common::temp_dir("pre-corrupt");
    let out = dir.join("c.bin");
    let count = run(recording(), &out, &Options::default()).expect("preprocess");
    assert!(count > 20, "{count} samples");
    assert_eq!(SampleCache::read(&out).expect("intact").samples.len() as u64, count);
    assert!(!partial(&out).exists(), "the partial file is renamed into place");
    let good = std::fs::read(&out).expect("read");

    let mut flipped = good.clone();
    let at = good.len() - 1000;
    flipped[at] ^= 0x10;
    std::fs::write(&out, &flipped).expect("write");
    let err = SampleCache::read(&out).expect_err("flipped bit");
    assert!(err.to_string().contains("checksum mismatch"), "{err}");
    let err = MappedCache::open(&out).expect_err("flipped bit");
    assert!(err.to_string().contains("checksum mismatch"), "{err}");

    std::fs::write(&out, &good[..good.len() - 7]).expect("write");
    let err = SampleCache::read(&out).expect_err("truncated");
    assert!(err.to_string().contains("truncated"), "{err}");
    let err = MappedCache::open(&out).expect_err("truncated");
    assert!(err.to_string().contains("truncated"), "{err}");

    let mut header = good.clone();
    header[40] ^= 0x01; // the stored checksum itself
    std::fs::write(&out, &header).expect("write");
    assert!(SampleCache::read(&out).is_err());
    assert!(MappedCache::open(&out).is_err());
}

#[test]
fn a_mapping_keeps_the_cache_it_opened_when_preprocess_replaces_it() {
    let dir = common::temp_dir("pre-replace");
    let out = dir.join("c.bin");
    run(recording(), &out, &Options::default()).expect("preprocess");
    let mapped = MappedCache::open(&out).expect("open");
    let last = mapped.len() - 1;
    let before = mapped.get(last).expect("last record");
    let shorter = run(recording(), &out, &Options { keep: 0.5, ..Options::default() }).expect("rewrite");
    assert!((shorter as usize) < mapped.len(), "the new cache is shorter");
    assert_eq!(mapped.get(last).expect("last record again"), before, "the old inode, still whole");
}

#[test]
fn thread_count_does_not_change_the_cache_and_keep_subsamples() {
    let dir = common::temp_dir("pre-jobs");
    let (a, b, c) = (dir.join("a.bin"), dir.join("b.bin"), dir.join("c.bin"));
    run(recording(), &a, &Options { jobs: 1, ..Options::default() }).expect("1 thread");
    run(recording(), &b, &Options { jobs: 2, ..Options::default() }).expect("2 threads");
    assert_eq!(std::fs::read(&a).expect("a"), std::fs::read(&b).expect("b"));
    let all = SampleCache::read(&a).expect("a").header.count;
    let half = run(recording(), &c, &Options { keep: 0.5, ..Options::default() }).expect("keep");
    assert!(half > all / 4 && half < all * 3 / 4, "{half} of {all}");
    let bad = Options { keep: 0.0, ..Options::default() };
    assert!(run(recording(), &c, &bad).is_err());
}
