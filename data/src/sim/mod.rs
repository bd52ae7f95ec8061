//! Microscopic two-carriageway highway simulator that writes the highD layout.
//!
//! IDM / ACC and (opt-in) Krauß car following ([`idm`], [`krauss`]), MOBIL lane changes with
//! a keep-right bias ([`mobil`]), heterogeneous cars, trucks and motorcycles drawn from a
//! per-recording population ([`driver`]), lateral wander inside the lane and minimum-jerk lane
//! changes ([`traffic`]), on-ramps and lane drops with forced merges ([`road`]), Poisson
//! inflow, and a tracker's errors (noise, outliers, dropouts, id switches: [`observe`]). It
//! steps at 25 Hz and records a 420 m section. [`profile`] draws whole scenes per seed. One
//! seeded `StdRng` drives each recording and all collections are ordered, so a seed gives
//! identical files.

pub mod driver;
pub mod idm;
pub mod krauss;
pub mod mobil;
pub mod observe;
pub mod profile;
pub mod road;
pub mod traffic;
pub mod writer;

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use rand::rngs::StdRng;
use rand::SeedableRng;
use rayon::prelude::*;

use crate::error::DataError;
pub use driver::Population;
use observe::Recorder;
pub use observe::Sensor;
pub use profile::Profile;
use road::{Direction, Road};
use traffic::{Demand, Traffic};
use writer::{HighdWriter, FRAME_RATE};

/// Highest demand per lane a configuration may ask for, vehicles/h: several times a lane's
/// capacity (about 2,400), so any jam can be made, while arrivals still come one at a time.
pub const MAX_FLOW: f32 = 20_000.0;

/// What to simulate: one recording.
#[derive(Debug, Clone, PartialEq)]
pub struct SimConfig {
    /// Recorded minutes (after the warm-up).
    pub minutes: f32,
    pub seed: u64,
    /// Recording id (file prefix `NN`).
    pub recording: u32,
    /// Simulated seconds before recording starts (fills the road).
    pub warmup_s: f32,
    /// Main lanes per direction.
    pub lanes: usize,
    pub lane_width: f32,
    /// On-ramp acceleration lane `[start, end)` along the road, m.
    pub ramp: Option<(f32, f32)>,
    /// Where the rightmost main lane ends, m.
    pub lane_drop: Option<f32>,
    /// Simulated road length, m (the recorded section is 450..870 m).
    pub road_length: f32,
    /// Vehicles per hour per main lane entering upstream.
    pub flow: f32,
    /// Vehicles per hour entering from the on-ramp (per direction).
    pub ramp_flow: f32,
    pub truck_share: f32,
    pub population: Population,
    pub sensor: Sensor,
    /// The profile the scene was drawn from, for summaries.
    pub label: String,
}

impl Default for SimConfig {
    /// The classic scene: 3 lanes of 3.75 m with an on-ramp whose merge saturates at
    /// 1200 veh/h/lane, German drivers, a drone camera.
    fn default() -> Self {
        Self {
            minutes: 10.0,
            seed: 1,
            recording: 1,
            warmup_s: 90.0,
            lanes: 3,
            lane_width: 3.75,
            ramp: Some((380.0, 680.0)),
            lane_drop: None,
            road_length: 1300.0,
            flow: 1200.0,
            ramp_flow: 450.0,
            truck_share: 0.2,
            population: Population::default(),
            sensor: Sensor::drone(),
            label: "classic".to_string(),
        }
    }
}

impl SimConfig {
    fn road(&self) -> Road {
        Road {
            ramp: self.ramp,
            drop: self.lane_drop,
            length: self.road_length,
            ..Road::new(self.lanes, self.lane_width)
        }
    }

    fn check(&self) -> Result<(), DataError> {
        let bad = |m: String| Err(DataError::Config(m));
        let road = self.road();
        if !(1..=6).contains(&self.lanes) || self.minutes <= 0.0 || !(self.minutes.is_finite()) {
            return bad(format!(
                "need 1..=6 lanes and minutes > 0 (got {} lanes, {} min)",
                self.lanes, self.minutes
            ));
        }
        let flows = 0.0..=MAX_FLOW;
        if !(flows.contains(&self.flow)
            && flows.contains(&self.ramp_flow)
            && (0.0..=1.0).contains(&self.truck_share))
        {
            return bad(format!(
                "flows must be 0 to {MAX_FLOW} vehicles/h and the truck share in 0..=1 (flow {}, ramp {}, trucks {})",
                self.flow, self.ramp_flow, self.truck_share
            ));
        }
        if !(2.5..=5.0).contains(&self.lane_width) {
            return bad(format!("lane width {} m: use 2.5 to 5 m", self.lane_width));
        }
        let p = &self.population;
        if !((0.0..=1.0).contains(&p.krauss_share) && p.krauss_a_max > 0.0) {
            return bad(format!(
                "the share of Krauss drivers must be in 0..=1 and their acceleration > 0 (got {} and {} m/s^2)",
                p.krauss_share, p.krauss_a_max
            ));
        }
        if self.lane_drop.is_some() && self.lanes < 2 {
            return bad("a lane drop needs at least 2 lanes".into());
        }
        let within = |s: f32| s > 0.0 && s < road.length;
        if self.ramp.is_some_and(|(a, b)| !(within(a) && within(b) && a < b))
            || self.lane_drop.is_some_and(|d| !within(d))
        {
            return bad(format!(
                "ramp {:?} and lane drop {:?} must lie on the {} m road",
                self.ramp, self.lane_drop, road.length
            ));
        }
        if road.section.1 > road.length {
            return bad(format!(
                "the road ({} m) must cover the recorded section {:?}",
                road.length, road.section
            ));
        }
        Ok(())
    }
}

/// Totals of a simulation run.
#[derive(Debug, Clone, PartialEq)]
pub struct SimSummary {
    pub recording: u32,
    pub label: String,
    /// Recorded ids (an id switch makes two of one vehicle).
    pub vehicles: usize,
    pub cars: usize,
    pub trucks: usize,
    /// laneId changes in the recorded rows.
    pub lane_changes: u64,
    /// Mean |xVelocity| over all recorded rows, m/s.
    pub mean_speed: f32,
    pub frames: u32,
    pub rows: u64,
    /// Times the anti-overlap guard acted (a sanity counter; expected 0).
    pub guard_hits: u64,
    pub files: [PathBuf; 3],
}

/// Runs a simulation and writes `NN_*.csv` into `out_dir`; `progress(done, total)` per second
/// of simulated time (in frames). The files appear complete or not at all: they are written
/// as `.partial` and renamed at the end.
pub fn simulate(
    cfg: &SimConfig,
    out_dir: &Path,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<SimSummary, DataError> {
    simulate_until(cfg, out_dir, progress, &|| false)
}

/// [`simulate`] that gives up with [`DataError::Interrupted`] once `stop()` is true (asked
/// once per second of simulated time), leaving no file of this recording behind.
pub fn simulate_until(
    cfg: &SimConfig,
    out_dir: &Path,
    progress: &mut dyn FnMut(u64, u64),
    stop: &dyn Fn() -> bool,
) -> Result<SimSummary, DataError> {
    cfg.check()?;
    let mut rng = StdRng::seed_from_u64(cfg.seed);
    let road = cfg.road();
    let demand = Demand { flow: cfg.flow, ramp_flow: cfg.ramp_flow, truck_share: cfg.truck_share };
    let mut carriageways = [
        (Direction::Upper, Traffic::new(road, demand, cfg.population, &mut rng)),
        (Direction::Lower, Traffic::new(road, demand, cfg.population, &mut rng)),
    ];
    let dt = 1.0 / FRAME_RATE;
    let warmup = (cfg.warmup_s * FRAME_RATE).round() as u64;
    let frames = (cfg.minutes * 60.0 * FRAME_RATE).round() as u32;
    let total = warmup + u64::from(frames);
    let mut recorder = Recorder::new(road, cfg.sensor, dt);
    let mut writer = HighdWriter::create(out_dir, cfg.recording)?;
    let mut rows = 0u64;
    for step in 0..total {
        let time = step as f64 * f64::from(dt);
        for (_, traffic) in &mut carriageways {
            traffic.step(time, dt, &mut rng);
        }
        if step >= warmup {
            let frame = (step - warmup + 1) as u32;
            for (dir, traffic) in &carriageways {
                recorder.observe(frame, *dir, traffic, &mut rng);
            }
            let done = recorder.take_finished();
            rows += done.iter().map(|l| l.rows.len() as u64).sum::<u64>();
            writer.push(done)?;
        }
        if step % 25 == 0 || step + 1 == total {
            progress(step + 1, total);
            if stop() {
                return Err(DataError::Interrupted);
            }
        }
    }
    let rest = recorder.take_all();
    rows += rest.iter().map(|l| l.rows.len() as u64).sum::<u64>();
    writer.push(rest)?;
    let files = writer.paths().clone();
    let metas = writer.finish(cfg.recording, frames, &road)?;
    let speed_sum: f64 = metas.iter().map(|m| m.speed_sum).sum();
    Ok(SimSummary {
        recording: cfg.recording,
        label: cfg.label.clone(),
        vehicles: metas.len(),
        cars: metas.iter().filter(|m| m.class == crate::VehicleClass::Car).count(),
        trucks: metas.iter().filter(|m| m.class == crate::VehicleClass::Truck).count(),
        lane_changes: metas.iter().map(|m| u64::from(m.lane_changes)).sum(),
        mean_speed: (speed_sum / rows.max(1) as f64) as f32,
        frames,
        rows,
        guard_hits: carriageways.iter().map(|(_, t)| t.guard_hits).sum(),
        files,
    })
}

/// Simulated frames (warm-up included) of a configuration.
pub fn total_frames(cfg: &SimConfig) -> u64 {
    ((cfg.warmup_s + cfg.minutes * 60.0) * FRAME_RATE).round() as u64
}

/// Runs every configuration into `out_dir` on `jobs` threads (each recording is independent
/// and holds only the vehicles in view), adding simulated frames to `done` as it goes.
/// Summaries come back in the order of `configs`. Once `stop` is set, the recordings in
/// progress are dropped and the call ends with [`DataError::Interrupted`]; finished ones stay.
pub fn simulate_many(
    configs: &[SimConfig],
    out_dir: &Path,
    jobs: usize,
    done: &AtomicU64,
    stop: &AtomicBool,
) -> Result<Vec<SimSummary>, DataError> {
    let mut ids: Vec<u32> = configs.iter().map(|c| c.recording).collect();
    ids.sort_unstable();
    if ids.windows(2).any(|w| w[0] == w[1]) {
        return Err(DataError::Config("every recording of a corpus needs its own id".into()));
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs.max(1))
        .build()
        .map_err(|e| DataError::Config(format!("cannot start {jobs} threads: {e}")))?;
    pool.install(|| {
        configs
            .par_iter()
            .map(|cfg| {
                let mut last = 0;
                let progress = &mut |d, _| {
                    done.fetch_add(d - last, Ordering::Relaxed);
                    last = d;
                };
                simulate_until(cfg, out_dir, progress, &|| stop.load(Ordering::Relaxed))
            })
            .collect()
    })
}
