//! Shared by the CLI tests: run the `lanecast` binary and insist that it succeeds.
#![allow(dead_code)]

use std::ffi::OsStr;
use std::path::Path;
use std::process::Command;

/// Runs `lanecast ARGS` (in `cwd` when given) and returns its stdout; panics with both streams
/// if it fails.
pub fn lanecast<S: AsRef<OsStr>>(args: impl IntoIterator<Item = S>, cwd: Option<&Path>) -> String {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_lanecast"));
    cmd.args(args);
    if let Some(dir) = cwd {
        cmd.current_dir(dir);
    }
    let out = cmd.output().expect("run lanecast");
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(out.status.success(), "lanecast failed:\n{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    stdout
}

/// An empty scratch directory for one test, named by `tag` and this process.
pub fn scratch(tag: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("lanecast-cli-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}
