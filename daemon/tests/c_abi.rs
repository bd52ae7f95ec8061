//! The C ABI against a real daemon: compiles `client/tests/c/predict.c` with the system `cc`
//! against `client/include/lanecast.h` and the client's cdylib, and runs it.
#![allow(clippy::unwrap_used)]

mod common;

use std::path::PathBuf;
use std::process::Command;

use common::{unique_service, Daemon};

fn find_client_cdylib() -> Option<PathBuf> {
    let exe = PathBuf::from(env!("CARGO_BIN_EXE_lanecastd"));
    let dir = exe.parent()?;
    [dir.to_path_buf(), dir.join("deps")]
        .into_iter()
        .map(|d| d.join("liblanecast_client.so"))
        .find(|p| p.exists())
}

#[test]
fn c_program_predicts_through_the_header() {
    let client_dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../client");
    let Some(lib) = find_client_cdylib() else {
        // Without the cdylib, at least the header's layout asserts must compile.
        let status = Command::new("cc")
            .args(["-std=c11", "-fsyntax-only", "-I"])
            .arg(client_dir.join("include"))
            .arg(client_dir.join("tests/c/predict.c"))
            .status();
        if let Ok(status) = status {
            assert!(status.success(), "header does not compile");
        }
        eprintln!("liblanecast_client.so not found next to lanecastd: ran the compile check only");
        return;
    };
    let out_dir = std::env::temp_dir().join(format!("lanecast-c-{}", std::process::id()));
    std::fs::create_dir_all(&out_dir).unwrap();
    let exe = out_dir.join("predict");
    let lib_dir = lib.parent().unwrap();
    let status = Command::new("cc")
        .args(["-std=c11", "-Wall", "-Werror", "-O1", "-I"])
        .arg(client_dir.join("include"))
        .arg(client_dir.join("tests/c/predict.c"))
        .arg("-o")
        .arg(&exe)
        .arg(&lib)
        .arg(format!("-Wl,-rpath,{}", lib_dir.display()))
        .status();
    let Ok(status) = status else {
        eprintln!("no system cc: C ABI test skipped");
        return;
    };
    assert!(status.success(), "compiling the C client failed");
    let daemon = Daemon::spawn(&unique_service("cabi"), &[]);
    let out = Command::new(&exe).arg(&daemon.service).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "C client failed: {stdout} {}", String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains("status 0 stream 42 seq 7"), "{stdout}");
    let _ = std::fs::remove_dir_all(&out_dir);
}
