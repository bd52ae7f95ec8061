//! Shared helpers of the multi-process tests: a spawned `lanecastd`, unique service names,
//! plausible vehicle groups.
#![allow(dead_code, clippy::unwrap_used)]

use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

use lanecast_client::{Client, ClientConfig, ClientError};
use lanecast_schema::{VehicleClass, VehicleGroup, VehicleState, N_NODES};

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

/// Small deterministic generator (xorshift) so tests need no rand dependency.
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        let mut x = self.0;
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        self.0 = x;
        x
    }
    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * ((self.next_u64() >> 40) as f32 / (1u64 << 24) as f32)
    }
}

/// A plausible 3-lane highway group: 16 steps at 5 Hz, target in the middle lane, some of the
/// 8 slots filled, everyone moving at constant velocity. Positions in a road frame (the daemon
/// re-centres).
pub fn sample_group(seed: u64, stream_id: u64, sequence: u64) -> VehicleGroup {
    let mut rng = Rng(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1);
    let mut g = VehicleGroup {
        stream_id,
        target_id: 1,
        sequence,
        sample_period_ns: 200_000_000,
        n_steps: 16,
        ..VehicleGroup::default()
    };
    // (slot, lane offset, longitudinal offset)
    let slots: [(usize, f32, f32); N_NODES] = [
        (0, 0.0, 0.0),
        (1, 1.0, 25.0),
        (2, 0.0, 30.0),
        (3, -1.0, 20.0),
        (4, 1.0, 1.0),
        (5, -1.0, -2.0),
        (6, 1.0, -25.0),
        (7, 0.0, -30.0),
        (8, -1.0, -20.0),
    ];
    let x0 = rng.range(0.0, 500.0);
    for (slot, lane, dx) in slots {
        if slot != 0 && rng.next_u64().is_multiple_of(4) {
            continue; // empty slot
        }
        let vx = rng.range(22.0, 34.0);
        let vy = if slot == 0 { rng.range(-0.5, 0.5) } else { 0.0 };
        let start = [x0 + dx + rng.range(-3.0, 3.0), 3.5 * lane + rng.range(-0.3, 0.3)];
        let class = if rng.next_u64().is_multiple_of(5) { VehicleClass::Truck } else { VehicleClass::Car };
        let (len, wid) = if class == VehicleClass::Truck { (12.0, 2.5) } else { (4.6, 1.8) };
        g.node_ids[slot] = 1 + slot as u64;
        for step in 0..16 {
            let t = step as f32 * 0.2;
            let pos = [start[0] + vx * t, start[1] + vy * t];
            g.states[step][slot] = VehicleState::new(pos, [vx, vy], len, wid, class);
        }
    }
    for step in 0..16 {
        g.timestamps_ns[step] = 1_000_000_000 + step as u64 * 200_000_000;
    }
    g
}
