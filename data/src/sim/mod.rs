//! Microscopic two-carriageway highway simulator that writes the highD layout.
//!
//! IDM car following ([`idm`]), MOBIL lane changes with a keep-right bias ([`mobil`]),
//! heterogeneous cars and trucks ([`driver`]), an on-ramp whose acceleration lane ends inside
//! the observed section (forced merges), Poisson inflow, correlated measurement noise. It
//! steps at 25 Hz and records a ~420 m section of a 1.3 km road ([`road`]). One seeded
//! `StdRng` drives everything and all collections are ordered, so a seed gives identical files.

pub mod driver;
pub mod idm;
pub mod mobil;
pub mod observe;
pub mod road;
pub mod traffic;
pub mod writer;

use std::path::{Path, PathBuf};

use rand::rngs::StdRng;
use rand::SeedableRng;

use crate::error::DataError;
use observe::{Noise, Recorder};
use road::{Direction, Road};
use traffic::{Demand, Traffic};
use writer::{HighdWriter, FRAME_RATE};

/// What to simulate.
#[derive(Debug, Clone, PartialEq)]
pub struct SimConfig {
    /// Recorded minutes (after the warm-up).
    pub minutes: f32,
    pub seed: u64,
    /// Main lanes per direction.
    pub lanes: usize,
    /// Vehicles per hour per main lane entering upstream.
    pub flow: f32,
    /// Vehicles per hour entering from the on-ramp (per direction).
    pub ramp_flow: f32,
    pub truck_share: f32,
    /// Simulated seconds before recording starts (fills the road).
    pub warmup_s: f32,
    /// Recording id (file prefix `NN`).
    pub recording: u32,
    pub noise: Noise,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            minutes: 10.0,
            seed: 1,
            lanes: 3,
            flow: 1200.0,
            ramp_flow: 450.0,
            truck_share: 0.2,
            warmup_s: 90.0,
            recording: 1,
            noise: Noise { longitudinal: 0.1, lateral: 0.05 },
        }
    }
}

/// Totals of a simulation run.
#[derive(Debug, Clone, PartialEq)]
pub struct SimSummary {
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

/// Runs a simulation and writes `NN_*.csv` into `out_dir`; `progress(done, total)` per second.
pub fn simulate(
    cfg: &SimConfig,
    out_dir: &Path,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<SimSummary, DataError> {
    if cfg.lanes == 0 || cfg.lanes > 6 || cfg.minutes <= 0.0 || cfg.flow < 0.0 {
        return Err(DataError::Config(format!(
            "need 1..=6 lanes, minutes > 0, flow >= 0 (got {} lanes, {} min, flow {})",
            cfg.lanes, cfg.minutes, cfg.flow
        )));
    }
    let mut rng = StdRng::seed_from_u64(cfg.seed);
    let road = Road::new(cfg.lanes);
    let demand = Demand { flow: cfg.flow, ramp_flow: cfg.ramp_flow, truck_share: cfg.truck_share };
    let mut carriageways = [
        (Direction::Upper, Traffic::new(road, demand, &mut rng)),
        (Direction::Lower, Traffic::new(road, demand, &mut rng)),
    ];
    let dt = 1.0 / FRAME_RATE;
    let warmup = (cfg.warmup_s * FRAME_RATE).round() as u64;
    let frames = (cfg.minutes * 60.0 * FRAME_RATE).round() as u32;
    let total = warmup + u64::from(frames);
    let mut recorder = Recorder::new(road, cfg.noise);
    let mut writer = HighdWriter::create(out_dir, cfg.recording)?;
    let mut rows = 0u64;
    for step in 0..total {
        let time = step as f64 * f64::from(dt);
        for (_, traffic) in &mut carriageways {
            traffic.step(time, dt, &mut rng);
        }
        if step >= warmup {
            let frame = (step - warmup + 1) as u32;
            for (dir, traffic) in &mut carriageways {
                recorder.observe(frame, *dir, traffic, &mut rng);
            }
            let done = recorder.take_finished(frame);
            rows += done.iter().map(|l| l.rows.len() as u64).sum::<u64>();
            writer.push(done)?;
        }
        if step % 25 == 0 || step + 1 == total {
            progress(step + 1, total);
        }
    }
    let rest = recorder.take_all();
    rows += rest.iter().map(|l| l.rows.len() as u64).sum::<u64>();
    writer.push(rest)?;
    let files = writer.paths().clone();
    let metas = writer.finish(cfg.recording, frames, &road)?;
    let speed_sum: f64 = metas.iter().map(|m| m.speed_sum).sum();
    Ok(SimSummary {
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
