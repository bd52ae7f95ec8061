//! `lanecast demo` end to end: a real lanecastd process, real shared memory, a simulated
//! recording streamed through the frame builder. And Ctrl-C in `lanecast soak`, which also starts
//! its own daemon.
#![allow(clippy::unwrap_used)]

use std::io::BufRead;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use lanecast_client::{Client, ClientConfig};

fn lanecastd() -> PathBuf {
    let path = Path::new(env!("CARGO_BIN_EXE_lanecast")).with_file_name("lanecastd");
    assert!(path.is_file(), "{} is missing: run the tests with `cargo test --workspace`", path.display());
    path
}

fn scratch(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("lanecast-demo-test-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn demo(service: &str, out: &Path, extra: &[&str]) -> Output {
    let output = Command::new(env!("CARGO_BIN_EXE_lanecast"))
        .args(["demo", "--minutes", "0.3", "--speed", "0", "--targets", "4", "--service", service])
        .arg("--out")
        .arg(out)
        .args(extra)
        .env("RUST_LOG", "warn")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(output.status.success(), "demo failed:\n{stdout}\n{}", String::from_utf8_lossy(&output.stderr));
    output
}

/// The numbers of the summary row `name` (RMSE at 1..5 s).
fn row(stdout: &str, name: &str) -> Vec<f64> {
    let line =
        stdout.lines().find(|l| l.starts_with(name)).unwrap_or_else(|| panic!("no {name} row:\n{stdout}"));
    line[name.len()..].split_whitespace().map(|v| v.parse().unwrap()).collect()
}

#[test]
fn demo_starts_a_daemon_scores_its_predictions_and_stops_it() {
    let service = format!("lcdemo-{}", std::process::id());
    let dir = scratch("own");
    let daemon = lanecastd();
    let output = demo(&service, &dir.join("fig"), &["--daemon", daemon.to_str().unwrap()]);
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(stdout.contains(&format!("starting {}", daemon.display())), "{stdout}");
    let seconds = stdout.lines().filter(|l| l.starts_with("t ")).count();
    assert!(seconds >= 15, "expected a line per simulated second:\n{stdout}");
    for name in ["fused", "most probable mode", "constant velocity"] {
        let rmse = row(&stdout, name);
        assert_eq!(rmse.len(), 5, "{stdout}");
        assert!(rmse.iter().all(|v| v.is_finite() && *v >= 0.0), "{name}: {rmse:?}");
        assert!(rmse[4] > rmse[0], "error must grow with the horizon: {name} {rmse:?}");
    }
    let answered = stdout.lines().find(|l| l.contains("groups answered")).unwrap();
    assert!(answered.ends_with(", 0 requests failed"), "{answered}");
    assert!(!stdout.contains("rejected "), "every demo group has a full history:\n{stdout}");
    for ext in ["png", "svg"] {
        let f = dir.join(format!("fig.{ext}"));
        assert!(std::fs::metadata(&f).map(|m| m.len() > 1000).unwrap_or(false), "{} missing", f.display());
    }
    // The daemon the demo started is gone with it.
    assert!(Client::connect(ClientConfig::new().service(&service)).is_err());
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn demo_uses_a_running_daemon_and_leaves_it_running() {
    let service = format!("lcdemo-running-{}", std::process::id());
    let mut daemon = Command::new(lanecastd())
        .args(["--service", &service])
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while Client::connect(ClientConfig::new().service(&service)).is_err() {
        assert!(start.elapsed() < Duration::from_secs(60), "lanecastd never came up");
        std::thread::sleep(Duration::from_millis(50));
    }
    let dir = scratch("running");
    let output = demo(&service, &dir.join("fig"), &[]);
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(stdout.contains("using the lanecastd already serving"), "{stdout}");
    assert!(daemon.try_wait().unwrap().is_none(), "the demo must not stop a daemon it did not start");
    assert!(Client::connect(ClientConfig::new().service(&service)).is_ok());
    let _ = daemon.kill();
    let _ = daemon.wait();
    let _ = std::fs::remove_dir_all(dir);
}

/// A demo whose requests all fail (no time at all to answer) exits non-zero and says why.
#[test]
fn demo_fails_loudly_when_requests_fail() {
    let service = format!("lcdemo-failing-{}", std::process::id());
    let dir = scratch("failing");
    let output = Command::new(env!("CARGO_BIN_EXE_lanecast"))
        .args(["demo", "--minutes", "0.3", "--speed", "0", "--targets", "2", "--timeout-ms", "0"])
        .args(["--service", &service, "--daemon", lanecastd().to_str().unwrap()])
        .arg("--out")
        .arg(dir.join("fig"))
        .env("RUST_LOG", "warn")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success(), "a demo with every request failed must not exit 0");
    assert!(stderr.contains("requests failed; most often"), "{stderr}");
    assert!(stderr.contains("did not answer within 0ns"), "{stderr}");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn negative_speed_is_refused_with_a_message() {
    let output =
        Command::new(env!("CARGO_BIN_EXE_lanecast")).args(["demo", "--speed", "-1"]).output().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success());
    assert!(stderr.contains("invalid value '-1' for '--speed <SPEED>': -1 is not allowed"), "{stderr}");
}

/// A soak with more clients than the daemon takes fails and says why: it reported "238 of 480
/// requests lost" and, in the table, 238 "other".
#[test]
fn a_soak_says_why_requests_failed() {
    let service = format!("lcsoak-full-{}", std::process::id());
    let output = Command::new(env!("CARGO_BIN_EXE_lanecast"))
        .args(["soak", "--minutes", "0.05", "--clients", "3", "--rate", "10", "--groups", "1"])
        .args(["--service", &service, "--daemon", lanecastd().to_str().unwrap()])
        .arg("--daemon-arg=--max-clients=2")
        .env("RUST_LOG", "warn")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success(), "{stderr}");
    assert!(stderr.contains("requests lost; the first: ") && stderr.contains("--max-clients"), "{stderr}");
}

/// Ctrl-C stops `lanecast soak` at once, while it waits for the daemon it started as during the
/// load, and it exits non-zero, stopping that daemon. A Ctrl-C during the daemon's start-up was
/// once forgotten, and the soak ran its full time.
#[test]
fn ctrl_c_stops_a_soak() {
    for (stage, after_line) in [("start-up", "starting "), ("load", "soak: ")] {
        let service = format!("lcsoak-ctrl-c-{stage}-{}", std::process::id());
        let mut soak = Command::new(env!("CARGO_BIN_EXE_lanecast"))
            .args(["soak", "--minutes", "1", "--clients", "1", "--rate", "10", "--groups", "1"])
            .args(["--service", &service, "--daemon", lanecastd().to_str().unwrap()])
            .env("RUST_LOG", "warn")
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let mut lines = std::io::BufReader::new(soak.stdout.take().unwrap()).lines();
        assert!(
            lines.by_ref().map_while(Result::ok).any(|l| l.starts_with(after_line)),
            "{stage}: no line '{after_line}...'"
        );
        assert!(Command::new("kill").args(["-INT", &soak.id().to_string()]).status().unwrap().success());
        let start = Instant::now();
        while soak.try_wait().unwrap().is_none() && start.elapsed() < Duration::from_secs(30) {
            std::thread::sleep(Duration::from_millis(50));
        }
        let running = soak.try_wait().unwrap().is_none();
        let _ = soak.kill();
        let output = soak.wait_with_output().unwrap();
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(!running, "{stage}: the soak still ran 30 s after its Ctrl-C");
        assert!(!output.status.success() && stderr.contains("interrupted"), "{stage}: {stderr}");
        assert!(Client::connect(ClientConfig::new().service(&service)).is_err(), "{stage}: daemon left");
    }
}
