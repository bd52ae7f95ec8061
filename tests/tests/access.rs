//! Access: who may connect. The daemon takes its iceoryx2 configuration only from an explicit
//! file (never `config/iceoryx2.toml` of its working directory), its shared memory and
//! iceoryx2 files are its own user's only, and another user is refused with a message that
//! says why.
#![allow(clippy::unwrap_used)]

use std::io::BufRead;
use std::os::unix::fs::MetadataExt;
use std::os::unix::process::CommandExt;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use lanecast_client::{Client, ClientConfig, ClientError};
use lanecast_schema::Status;
use lanecast_system_tests::{
    client_exe, daemon_command, daemon_exe, highway_group, sigterm, start, unique_service, Daemon, GIVE_UP,
};

/// A scratch directory removed at the end.
struct Scratch(std::path::PathBuf);

impl Scratch {
    fn new(tag: &str) -> Self {
        let dir = std::env::temp_dir().join(unique_service(tag));
        std::fs::create_dir_all(&dir).unwrap();
        Self(dir)
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// An iceoryx2 configuration that puts everything elsewhere (another prefix and root path).
fn elsewhere(dir: &std::path::Path) -> String {
    format!("[global]\nroot-path = '{}/iox'\nprefix = 'lcx_'\n", dir.display())
}

fn connects(config: ClientConfig) -> bool {
    let start = Instant::now();
    loop {
        match Client::connect(config.clone()) {
            Ok(_) => return true,
            Err(ClientError::NoDaemon { .. }) if start.elapsed() < Duration::from_secs(2) => {
                std::thread::sleep(Duration::from_millis(20))
            }
            Err(_) => return false,
        }
    }
}

#[test]
fn iceoryx2_config_comes_only_from_an_explicit_file() {
    let scratch = Scratch::new("cfg");
    std::fs::create_dir_all(scratch.0.join("config")).unwrap();
    std::fs::write(scratch.0.join("config/iceoryx2.toml"), elsewhere(&scratch.0)).unwrap();
    // Started from a directory with config/iceoryx2.toml: the file is ignored, the daemon is
    // where a client with the defaults finds it.
    let service = unique_service("cwd");
    let mut child = start(daemon_exe!(), &service, &[], Some(&scratch.0));
    let served = connects_eventually(ClientConfig::new().service(&service));
    let _ = child.kill();
    let _ = child.wait();
    assert!(served, "a daemon started in a directory with config/iceoryx2.toml moved away from the defaults");

    // Given the same file explicitly, it is used: only a client with that file finds the daemon.
    let file = scratch.0.join("iceoryx2.toml");
    std::fs::write(&file, elsewhere(&scratch.0)).unwrap();
    let service = unique_service("explicit");
    let args = ["--iceoryx2-config".to_string(), file.display().to_string()];
    let mut child = start(daemon_exe!(), &service, &args, None);
    let with_file = ClientConfig::new().service(&service).iceoryx2_config(&file);
    assert!(connects_eventually(with_file.clone()), "a client with the daemon's file must connect");
    assert!(!connects(ClientConfig::new().service(&service)), "a client with the defaults must not");
    let mut client = Client::connect(with_file).unwrap();
    let view = client.predict(&[highway_group(1, 1, 1)], Duration::from_secs(30)).unwrap();
    assert_eq!(view[0].status(), Some(Status::Ok));
    let _ = child.kill();
    let _ = child.wait();
}

fn connects_eventually(config: ClientConfig) -> bool {
    let start = Instant::now();
    while start.elapsed() < GIVE_UP {
        if Client::connect(config.clone()).is_ok() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    false
}

#[test]
fn shared_memory_is_the_daemons_user_only_and_others_are_told_why() {
    let daemon = Daemon::spawn(daemon_exe!(), &unique_service("perm"), &[]);
    let _client = daemon.client();
    // Every file the daemon maps or holds, but iceoryx2's machine-wide id counter.
    let files = lanecast_load::probe::shm_files(daemon.pid());
    let mut counter = None;
    for f in &files {
        let path = f.trim_end_matches(" (deleted)");
        let Ok(meta) = std::fs::metadata(path) else { continue };
        let mode = meta.mode() & 0o777;
        if path.ends_with(".global_mgmt") {
            counter = Some(mode);
            continue;
        }
        assert_eq!(mode & 0o077, 0, "{path} has mode {mode:o}: open beyond its owner");
    }
    let counter = counter.map_or("not mapped".to_string(), |m| format!("{m:o}"));
    println!(
        "{} shared-memory files of the daemon, all owner-only; iceoryx2's global id counter: {counter}",
        files.len()
    );
    let root = std::path::Path::new("/tmp/iceoryx2");
    if let Ok(meta) = std::fs::metadata(root) {
        assert_eq!(meta.mode() & 0o007, 0, "{} has mode {:o}", root.display(), meta.mode() & 0o777);
    }
    // Another user (nobody) is refused with a message that says so, when connecting and when
    // reading the status record (the probe's path once said "NodeCreationFailure::InternalError").
    // Needs root to switch.
    if std::fs::read_to_string("/proc/self/status").unwrap().lines().any(|l| l.starts_with("Uid:\t0\t")) {
        for mode in ["connect", "status"] {
            let out = Command::new(client_exe!())
                .args([mode, &daemon.service])
                .uid(65534)
                .gid(65534)
                .output()
                .unwrap();
            let stdout = String::from_utf8_lossy(&out.stdout);
            println!("{mode} as uid 65534: {stdout}");
            assert!(!out.status.success());
            assert!(stdout.contains("permission denied") && stdout.contains("uid 65534"), "{mode}: {stdout}");
        }
    } else {
        println!("not root: the other-user check needs root to switch users and was not run");
    }
}

#[test]
fn the_daemon_reports_who_can_connect() {
    let mut child = daemon_command(daemon_exe!(), &unique_service("who"), &[])
        .env("RUST_LOG", "info")
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = std::io::BufReader::new(child.stderr.take().unwrap()).lines();
    let line = lines.by_ref().map_while(Result::ok).find(|l| l.contains("access:"));
    sigterm(&child);
    lines.for_each(drop);
    child.wait().unwrap();
    let line = line.expect("lanecastd stopped without its access line");
    let uid = std::fs::metadata("/proc/self").unwrap().uid();
    println!("{line}");
    assert!(line.contains("mode 0600:"), "{line}");
    let who =
        if uid == 0 { "only root can connect".to_string() } else { format!("only uid {uid} (and root)") };
    assert!(line.contains(&who), "expected '{who}' in: {line}");
}
