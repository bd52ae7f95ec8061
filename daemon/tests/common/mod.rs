//! Shared helpers of the multi-process tests: a spawned `lanecastd`, unique service names,
//! plausible vehicle groups.
#![allow(dead_code, clippy::unwrap_used)]

use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

use lanecast_client::{Client, ClientConfig, ClientError};
use lanecast_schema::VehicleGroup;

/// Generous bound on waiting for a daemon to come up (not asserted as a duration: a test only
/// fails if the daemon never comes up).
const START_GIVE_UP: Duration = Duration::from_secs(60);

static COUNTER: AtomicU32 = AtomicU32::new(0);

/// A service name no other test (or test run) uses.
pub fn unique_service(tag: &str) -> String {
    let nanos =
        std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.subsec_nanos());
    format!("lctest-{tag}-{}-{nanos:x}-{}", std::process::id(), COUNTER.fetch_add(1, Ordering::Relaxed))
}

/// A `lanecastd` child process, stopped with SIGTERM when dropped.
pub struct Daemon {
    pub child: Child,
    pub service: String,
}

impl Daemon {
    pub fn spawn(service: &str, extra: &[&str]) -> Self {
        let child = Command::new(env!("CARGO_BIN_EXE_lanecastd"))
            .args(["--service", service, "--wait", "block"])
            .args(extra)
            .env("RUST_LOG", "warn")
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("spawning lanecastd");
        let daemon = Self { child, service: service.to_string() };
        daemon.wait_ready();
        daemon
    }

    /// Blocks until a client can connect.
    pub fn wait_ready(&self) {
        let start = Instant::now();
        loop {
            match Client::connect(self.client_config()) {
                Ok(_) => return,
                Err(e) if start.elapsed() > START_GIVE_UP => panic!("lanecastd never came up: {e}"),
                Err(_) => std::thread::sleep(Duration::from_millis(50)),
            }
        }
    }

    pub fn client_config(&self) -> ClientConfig {
        ClientConfig::new().service(&self.service)
    }

    pub fn client(&self) -> Client {
        Client::connect(self.client_config()).expect("connecting to lanecastd")
    }

    pub fn kill9(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    pub fn terminate(&mut self) -> std::process::ExitStatus {
        let pid = self.child.id().to_string();
        let _ = Command::new("kill").args(["-TERM", &pid]).status();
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

/// Retries `predict` until it succeeds (the daemon may still be starting); panics after a
/// generous bound.
pub fn predict_eventually(client: &mut Client, groups: &[VehicleGroup]) -> Vec<lanecast_schema::Prediction> {
    let start = Instant::now();
    loop {
        match client.predict(groups, Duration::from_secs(5)) {
            Ok(view) => return view.to_vec(),
            Err(e) if start.elapsed() > START_GIVE_UP => panic!("predict never succeeded: {e}"),
            Err(ClientError::BadRequest(e)) => panic!("bad request: {e}"),
            Err(_) => std::thread::sleep(Duration::from_millis(50)),
        }
    }
}

/// The load tool's generator and highway group, so tests and `lanecast soak` send the same
/// traffic.
#[allow(unused_imports)]
pub use lanecast_load::groups::{highway_group as sample_group, Rng};
