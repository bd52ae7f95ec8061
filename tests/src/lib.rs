//! Helpers of the system suites: a real `lanecastd` process, unique service names, a raw
//! iceoryx2 client that can lie in its chunk headers and write any bytes, and the child client binary (`lanecast-test-client`).
//!
//! Every suite has a short variant that always runs (CI) and a long one behind
//! `LANECAST_LONG=1`; see tests/README.md. No suite asserts a wall-clock duration: durations
//! are printed, outcomes are asserted.
#![allow(clippy::unwrap_used)]

pub mod raw;

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

use lanecast_client::{Client, ClientConfig, ClientError};
use lanecast_load::probe;

pub use lanecast_load::groups::{highway_group, Rng};

/// The daemon under test (`lanecastd::cli::main` built as `lanecastd-systest`).
#[macro_export]
macro_rules! daemon_exe {
    () => {
        env!("CARGO_BIN_EXE_lanecastd-systest")
    };
}

/// The child client (`src/bin/test_client.rs`).
#[macro_export]
macro_rules! client_exe {
    () => {
        env!("CARGO_BIN_EXE_lanecast-test-client")
    };
}

/// Generous bound on waiting for a daemon to come up: only a daemon that never comes up fails.
pub const GIVE_UP: Duration = Duration::from_secs(60);

static COUNTER: AtomicU32 = AtomicU32::new(0);

/// Whether the long variants run (`LANECAST_LONG=1`).
pub fn long() -> bool {
    std::env::var("LANECAST_LONG").is_ok_and(|v| v == "1")
}

/// `short` normally, `long` under `LANECAST_LONG=1`, or the value of the variable `name`.
pub fn scale(name: &str, short: u64, long_value: u64) -> u64 {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(if long() { long_value } else { short })
}

/// A service name no other test (or test run, or engineer) uses.
pub fn unique_service(tag: &str) -> String {
    let nanos =
        std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.subsec_nanos());
    format!("lcsys-{tag}-{}-{nanos:x}-{}", std::process::id(), COUNTER.fetch_add(1, Ordering::Relaxed))
}

/// A `lanecastd` child process, stopped with SIGTERM when dropped.
#[derive(Debug)]
pub struct Daemon {
    pub child: Child,
    pub service: String,
    exe: String,
    args: Vec<String>,
}

impl Daemon {
    /// Starts `exe --service service --wait block args...` and waits until it has published its
    /// first status record (every port and thread is up).
    pub fn spawn(exe: &str, service: &str, args: &[&str]) -> Self {
        let args: Vec<String> = args.iter().map(|s| s.to_string()).collect();
        let child = start(exe, service, &args, None);
        let daemon = Self { child, service: service.to_string(), exe: exe.to_string(), args };
        daemon.wait_ready();
        let start = Instant::now();
        while let Err(e) = lanecast_client::read_status(service, Duration::from_secs(1)) {
            assert!(start.elapsed() < GIVE_UP, "no status record from lanecastd: {e}");
            std::thread::sleep(Duration::from_millis(5));
        }
        daemon
    }

    /// The same daemon started anew (after [`Daemon::kill9`]); returns when it serves.
    pub fn restart(&mut self) {
        self.child = start(&self.exe, &self.service, &self.args, None);
        self.wait_ready();
    }

    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Blocks until this daemon's server port is registered (the moment it serves; checked
    /// every millisecond on the service's shared state, cheaper and closer than a connect).
    pub fn wait_ready(&self) {
        use iceoryx2::prelude::*;
        let node = NodeBuilder::new()
            .config(&iceoryx2::config::Config::default())
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<lanecast_schema::protocol::Ipc>()
            .unwrap();
        let name = ServiceName::new(&lanecast_schema::request_service_name(&self.service)).unwrap();
        let start = Instant::now();
        let mut service = None;
        loop {
            assert!(start.elapsed() < GIVE_UP, "lanecastd on '{}' never came up", self.service);
            if service.is_none() {
                service = node
                    .service_builder(&name)
                    .request_response::<[lanecast_schema::VehicleGroup], [lanecast_schema::Prediction]>()
                    .request_user_header::<lanecast_schema::RequestHeader>()
                    .response_user_header::<lanecast_schema::ResponseHeader>()
                    .open()
                    .ok();
            }
            let mut serving = false;
            if let Some(s) = &service {
                s.dynamic_config().list_servers(|d| {
                    serving |= d
                        .node_id
                        .pid::<lanecast_schema::protocol::Ipc>()
                        .is_ok_and(|p| p.value() as u32 == self.pid());
                    CallbackProgression::Continue
                });
            }
            if serving {
                return;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    pub fn client_config(&self) -> ClientConfig {
        ClientConfig::new().service(&self.service)
    }

    pub fn client(&self) -> Client {
        Client::connect(self.client_config()).expect("connecting to lanecastd")
    }

    /// RSS, fds and shared-memory files of the daemon now.
    pub fn sample(&self) -> probe::Sample {
        probe::sample(self.pid()).expect("the daemon is running")
    }

    /// Waits (bounded by [`GIVE_UP`]) until `done(sample)` holds, and returns that sample, or the
    /// last one if it never does.
    pub fn sample_until(&self, done: impl Fn(&probe::Sample) -> bool) -> probe::Sample {
        let start = Instant::now();
        loop {
            let s = self.sample();
            if done(&s) || start.elapsed() > GIVE_UP {
                return s;
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    pub fn kill9(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    pub fn terminate(&mut self) -> std::process::ExitStatus {
        sigterm(&self.child);
        self.child.wait().expect("waiting for lanecastd")
    }
}

impl Drop for Daemon {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            self.terminate();
        }
    }
}

/// Starts the daemon process without waiting for it; `cwd` is its working directory.
/// `LANECAST_DAEMON_ARGS` (split on whitespace) comes after `args`, so a suite can be run
/// against another configuration (e.g. `--batch-slice-ms 2`) without editing it.
pub fn start(exe: &str, service: &str, args: &[String], cwd: Option<&Path>) -> Child {
    let mut cmd = daemon_command(exe, service, args);
    if let Some(dir) = cwd {
        cmd.current_dir(dir);
    }
    cmd.spawn().expect("spawning lanecastd")
}

/// The command [`start`] runs: its log (`LANECAST_DAEMON_LOG`, default errors only) on this
/// process's stderr, its stdout discarded.
pub fn daemon_command(exe: &str, service: &str, args: &[String]) -> Command {
    let extra = std::env::var("LANECAST_DAEMON_ARGS").unwrap_or_default();
    let mut cmd = Command::new(exe);
    cmd.args(["--service", service, "--wait", "block"])
        .args(args)
        .args(extra.split_whitespace())
        .env("RUST_LOG", std::env::var("LANECAST_DAEMON_LOG").unwrap_or_else(|_| "error".into()))
        .stdout(Stdio::null())
        .stderr(Stdio::inherit());
    cmd
}

/// Asks a daemon process to stop (SIGTERM: a clean stop removes its shared memory).
pub fn sigterm(child: &Child) {
    // SAFETY: plain kill(2) on our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
}

/// Retries `predict` until it succeeds (the daemon may still be starting); panics after
/// [`GIVE_UP`].
pub fn predict_eventually(
    client: &mut Client,
    groups: &[lanecast_schema::VehicleGroup],
) -> Vec<lanecast_schema::Prediction> {
    let start = Instant::now();
    loop {
        match client.predict(groups, Duration::from_secs(5)) {
            Ok(view) => return view.to_vec(),
            Err(e) if start.elapsed() > GIVE_UP => panic!("predict never succeeded: {e}"),
            Err(ClientError::BadRequest(e)) => panic!("bad request: {e}"),
            Err(_) => std::thread::sleep(Duration::from_millis(20)),
        }
    }
}

/// A child client process (`lanecast-test-client MODE SERVICE`), killed with -9 when dropped.
#[derive(Debug)]
pub struct ChildClient {
    pub child: Child,
}

impl ChildClient {
    /// Starts the child client and waits for it to print `ready` (it has an answer, or its port is up).
    pub fn spawn(exe: &str, mode: &str, service: &str, extra: &[&str]) -> Self {
        let mut child = Command::new(exe)
            .args([mode, service])
            .args(extra)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("spawning lanecast-test-client");
        let stdout = child.stdout.take().expect("piped");
        let mut lines = std::io::BufRead::lines(std::io::BufReader::new(stdout));
        assert!(lines.any(|l| l.is_ok_and(|l| l == "ready")), "child client {mode} never got ready");
        Self { child }
    }

    pub fn kill9(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Drop for ChildClient {
    fn drop(&mut self) {
        self.kill9();
    }
}
