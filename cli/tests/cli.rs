//! `lanecast simulate` then `lanecast preprocess`, as in the README.

use std::process::Command;

use lanecast_data::SampleCache;

mod common;
use common::{lanecast, scratch};

#[test]
fn simulate_then_preprocess() {
    let dir = scratch("readme");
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

/// Runs `lanecast ARGS` in `dir`, expecting failure; returns stderr.
fn fails(args: &[&str], dir: &std::path::Path) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_lanecast")).args(args).current_dir(dir).output().expect("run");
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!out.status.success(), "{args:?} succeeded:\n{}", String::from_utf8_lossy(&out.stdout));
    stderr
}

#[test]
fn preprocess_exits_non_zero_on_bad_input() {
    let dir = scratch("bad");
    // 6 s of traffic: readable, but no target with 3 s of history and 5 s of future.
    lanecast(["simulate", "--minutes", "0.1", "--seed", "3", "--out", "short"], Some(&dir));
    let err = fails(&["preprocess", "--highd", "short", "--out", "short.bin"], &dir);
    assert!(err.contains("no usable samples"), "{err}");
    assert!(!dir.join("short.bin").exists() && !dir.join("short.bin.partial").exists());

    let err = fails(&["preprocess", "--highd", "short", "--out", "s.bin", "--stride", "0"], &dir);
    assert!(err.contains("--stride 0"), "{err}");

    // A NaN in the y of a kept row (a frame on the 5 Hz grid): file and line are named.
    let tracks = dir.join("short").join("01_tracks.csv");
    let text = std::fs::read_to_string(&tracks).expect("read");
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let kept =
        |l: &String| l.split(',').next().and_then(|f| f.parse::<u32>().ok()).is_some_and(|f| f % 5 == 0);
    let row = (1..lines.len()).find(|&i| kept(&lines[i])).expect("a kept row");
    let mut fields: Vec<&str> = lines[row].split(',').collect();
    fields[3] = "NaN";
    lines[row] = fields.join(",");
    std::fs::write(&tracks, lines.join("\n") + "\n").expect("write");
    let err = fails(&["preprocess", "--highd", "short", "--out", "short.bin"], &dir);
    let line = format!("line {}:", row + 1);
    assert!(
        err.contains("01_tracks.csv") && err.contains(&line) && err.contains("not a finite number"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(dir);
}

/// Ctrl-C during `simulate` drops the recording in progress and says so; an earlier recording
/// of the same number keeps its bytes (it was once truncated in place). Absurd demand is refused
/// (it once never finished: arrivals without end at one instant).
#[test]
fn simulate_interrupted_leaves_the_last_good_recording_and_says_so() {
    let dir = scratch("sigint");
    lanecast(["simulate", "--minutes", "0.2", "--seed", "3", "--out", "rec"], Some(&dir));
    let files =
        ["01_tracks.csv", "01_tracksMeta.csv", "01_recordingMeta.csv"].map(|f| dir.join("rec").join(f));
    let before = files.clone().map(|f| std::fs::read(f).expect("first recording"));

    let child = Command::new(env!("CARGO_BIN_EXE_lanecast"))
        .args(["simulate", "--minutes", "60", "--seed", "4", "--jobs", "1", "--out", "rec"])
        .current_dir(&dir)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("spawn");
    let partial = dir.join("rec/01_tracks.csv.partial");
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(120);
    while !partial.exists() && std::time::Instant::now() < deadline {
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    assert!(partial.exists(), "the run never started writing");
    let pid = child.id().to_string();
    assert!(Command::new("kill").args(["-INT", &pid]).status().expect("kill").success());
    let out = child.wait_with_output().expect("wait");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && stderr.contains("interrupted: the recordings in progress were dropped"),
        "{stderr}"
    );
    assert!(!partial.exists() && !dir.join("rec/01_tracksMeta.csv.partial").exists());
    for (f, bytes) in files.iter().zip(&before) {
        assert_eq!(&std::fs::read(f).expect("still there"), bytes, "{} changed", f.display());
    }

    for flow in ["1e30", "inf", "NaN"] {
        let err = fails(&["simulate", "--minutes", "0.1", "--flow", flow, "--out", "x"], &dir);
        assert!(err.contains("flows must be 0 to 20000 vehicles/h"), "{flow}: {err}");
    }
    let _ = std::fs::remove_dir_all(dir);
}

/// Training options a run cannot mean are refused before any work (NaN once trained to NaN
/// weights and exited 0; --samples-per-epoch 0 saved untrained weights as the best).
#[test]
fn train_refuses_options_no_run_can_mean() {
    let dir = std::env::temp_dir();
    for (option, value, want) in [
        ("--lr", "NaN", "give a finite number above 0"),
        ("--lr", "-1", "give a finite number above 0"),
        ("--lr-decay", "NaN", "above 0 and at most 1"),
        ("--lr-decay", "1.5", "above 0 and at most 1"),
        ("--clip", "-1", "give a finite number above 0"),
        ("--horizon-smoothness", "-5", "of at least 0"),
        ("--intention-weight", "inf", "of at least 0"),
        ("--epochs", "0", "at least 1"),
        ("--batch", "0", "at least 1"),
        ("--samples-per-epoch", "0", "at least 1"),
    ] {
        let err =
            fails(&["train", "--cache", "none.bin", "--out", "none", &format!("{option}={value}")], &dir);
        assert!(err.contains(option) && err.contains(want), "{option} {value}: {err}");
    }
}

/// A soak with no client sent nothing and once reported success (exit 0).
#[test]
fn soak_refuses_counts_of_zero() {
    for option in ["--clients", "--max-in-flight", "--interval-s"] {
        let err = fails(
            &["soak", "--service", "lanecast-cli-no-soak", &format!("{option}=0")],
            &std::env::temp_dir(),
        );
        assert!(err.contains(option) && err.contains("at least 1"), "{option}: {err}");
    }
}

/// An empty service name is refused as such: probe suggested `lanecastd --service `, which
/// the daemon refuses.
#[test]
fn an_empty_service_name_is_refused() {
    for command in ["probe", "stats", "reload"] {
        let err = fails(&[command, "--service", ""], &std::env::temp_dir());
        assert!(err.contains("the service name is empty"), "{command}: {err}");
    }
}

/// A reader that leaves early (`lanecast ... | head`) ends the command quietly: it once
/// panicked in println! with exit code 101.
#[test]
fn a_closed_pipe_is_no_panic() {
    let dir = std::env::temp_dir().join(format!("lanecast-cli-pipe-{}", std::process::id()));
    let mut child = Command::new(env!("CARGO_BIN_EXE_lanecast"))
        .args(["simulate", "--minutes", "0.1", "--out"])
        .arg(&dir)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("spawn");
    drop(child.stdout.take());
    let out = child.wait_with_output().expect("wait");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.code() != Some(101) && !stderr.contains("panicked"), "{:?}: {stderr}", out.status);
    let _ = std::fs::remove_dir_all(dir);
}

/// A cache made for another history length is refused by name before evaluation or training
/// (its samples used to fail one by one, without the file's name).
#[test]
fn a_cache_for_another_horizon_is_refused_by_name() {
    let dir = scratch("horizon");
    lanecast(["simulate", "--minutes", "0.5", "--seed", "3", "--out", "rec"], Some(&dir));
    let cfg = lanecast_data::SampleConfig { history: 8, ..lanecast_data::SampleConfig::default() };
    let recs = lanecast_data::highd::read_dir(&dir.join("rec"), cfg.dt).expect("read");
    let mut w = lanecast_data::CacheWriter::create(&dir.join("t8.bin"), &cfg).expect("create");
    recs.iter().flat_map(|r| lanecast_data::extract_samples(r, &cfg)).for_each(|s| w.push(&s).expect("push"));
    assert!(w.finish().expect("finish").count > 0);
    let want = "t8.bin: its samples have 8 history and 25 future steps of 0.2 s, the model needs 16 and 25";
    for args in [
        &["eval", "--cache", "t8.bin", "--split", "all"][..],
        &["calibrate", "--cache", "t8.bin", "--split", "all", "--out", "x.safetensors"],
        &["train", "--cache", "t8.bin", "--out", "x", "--epochs", "1"],
    ] {
        let err = fails(args, &dir);
        assert!(err.contains(want), "{args:?}: {err}");
    }
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn counts_that_would_wrap_are_refused() {
    let dir = std::env::temp_dir();
    let err = fails(&["simulate", "--out", "x", "--recording", "4294967295", "--recordings", "2"], &dir);
    assert!(err.contains("the ids would pass 4294967295"), "{err}");
    let err = fails(&["probe", "--service", "lctest-none", "--timeout-ms", "0"], &dir);
    assert!(err.contains("--timeout-ms"), "{err}");
    for args in
        [&["preprocess", "--highd", "x", "--out", "y", "--jobs", "100000"][..], &["eval", "--threads", "0"]]
    {
        let err = fails(args, &dir);
        assert!(err.contains("give 1 to 256 threads"), "{args:?}: {err}");
    }
}
