//! `lanecast simulate`: recordings in the highD layout from the built-in simulator, one or a
//! corpus of many (in parallel), from the classic scene or a named profile.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use anyhow::Context;
use lanecast_data::sim::{simulate_many, total_frames, Profile, Sensor, SimConfig, SimSummary};
use lanecast_data::DataError;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Output directory (gets NN_tracks.csv, NN_tracksMeta.csv, NN_recordingMeta.csv per recording).
    #[arg(long)]
    out: PathBuf,
    /// Recorded minutes per recording.
    #[arg(long, default_value_t = 10.0)]
    minutes: f32,
    /// Seed of the first recording; recording k uses seed + k.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Scene profile: free, dense, stop-and-go, merge, lane-drop or mixed (one of them per
    /// seed). Each draws lanes, lane width, demand, drivers and sensor per recording. Without
    /// it: the classic scene (3 lanes of 3.75 m, an on-ramp, a drone camera).
    #[arg(long)]
    profile: Option<String>,
    /// Recordings to simulate.
    #[arg(long, default_value_t = 1)]
    recordings: u32,
    /// Id of the first recording, the NN of the file names.
    #[arg(long, default_value_t = 1)]
    recording: u32,
    /// Recordings simulated in parallel (default: every core).
    #[arg(long, value_parser = crate::thread_count)]
    jobs: Option<usize>,
    /// Sensor errors instead of the scene's: drone, ngsim, onboard or exact.
    #[arg(long)]
    sensor: Option<String>,
    /// Main lanes per direction instead of the scene's.
    #[arg(long)]
    lanes: Option<usize>,
    /// Lane width in metres instead of the scene's.
    #[arg(long)]
    lane_width: Option<f32>,
    /// Inflow in vehicles per hour per main lane instead of the scene's.
    #[arg(long)]
    flow: Option<f32>,
    /// Vehicles per hour from the on-ramp (per direction) instead of the scene's.
    #[arg(long)]
    ramp_flow: Option<f32>,
    /// Share of drivers (0 to 1) who follow the Krauß safe-speed model instead of IDM/ACC,
    /// with its higher accelerations (data/README.md, "A second car-following family, opt-in").
    #[arg(long, default_value_t = 0.0)]
    krauss_share: f32,
}

impl Args {
    fn configs(&self) -> anyhow::Result<Vec<SimConfig>> {
        anyhow::ensure!(self.recordings > 0, "--recordings 0: simulate at least one recording");
        anyhow::ensure!(
            self.recording.checked_add(self.recordings - 1).is_some(),
            "--recording {} with --recordings {}: the ids would pass {}",
            self.recording,
            self.recordings,
            u32::MAX
        );
        let profile = match &self.profile {
            Some(name) => Some(Profile::from_name(name).with_context(|| {
                let names: Vec<&str> = Profile::ALL.iter().map(|p| p.name()).collect();
                format!("unknown --profile {name:?}: use one of {}", names.join(", "))
            })?),
            None => None,
        };
        let sensor =
            match &self.sensor {
                Some(name) => Some(Sensor::named(name).with_context(|| {
                    format!("unknown --sensor {name:?}: use drone, ngsim, onboard or exact")
                })?),
                None => None,
            };
        let configs = (0..self.recordings)
            .map(|k| {
                let (seed, recording) = (self.seed.wrapping_add(u64::from(k)), self.recording + k);
                let mut cfg = match profile {
                    Some(p) => p.draw(seed, recording),
                    None => SimConfig { seed, recording, ..SimConfig::default() },
                };
                cfg.minutes = self.minutes;
                cfg.sensor = sensor.unwrap_or(cfg.sensor);
                cfg.lanes = self.lanes.unwrap_or(cfg.lanes);
                cfg.lane_width = self.lane_width.unwrap_or(cfg.lane_width);
                cfg.flow = self.flow.unwrap_or(cfg.flow);
                cfg.ramp_flow = self.ramp_flow.unwrap_or(cfg.ramp_flow);
                cfg.population.krauss_share = self.krauss_share;
                cfg
            })
            .collect();
        Ok(configs)
    }
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    let configs = args.configs()?;
    let jobs = args.jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let total: u64 = configs.iter().map(total_frames).sum();
    let (done, stop) = (AtomicU64::new(0), AtomicBool::new(false));
    let start = Instant::now();
    let mut bar = crate::progress::bar("frames simulated")?;
    let interrupt = crate::interrupt::Interrupt::catch()?; // Ctrl-C stops the recordings cleanly
    let summaries = std::thread::scope(|scope| {
        let work = scope.spawn(|| simulate_many(&configs, &args.out, jobs, &done, &stop));
        while !work.is_finished() {
            bar.set(done.load(Ordering::Relaxed), total);
            if interrupt.requested() {
                stop.store(true, Ordering::Relaxed);
            }
            std::thread::sleep(Duration::from_millis(200));
        }
        work.join().map_err(|_| anyhow::anyhow!("a simulation thread panicked"))
    })?;
    let summaries = match summaries {
        Err(DataError::Interrupted) => anyhow::bail!(
            "interrupted: the recordings in progress were dropped (no partial file, and files of an earlier run with \
             their numbers are untouched); the recordings finished before are complete in {}",
            args.out.display()
        ),
        other => other.with_context(|| format!("simulating into {}", args.out.display()))?,
    };
    bar.finish();
    for (cfg, s) in configs.iter().zip(&summaries) {
        print_summary(cfg, s);
    }
    let bytes: u64 = summaries
        .iter()
        .flat_map(|s| &s.files)
        .filter_map(|f| std::fs::metadata(f).ok())
        .map(|m| m.len())
        .sum();
    let hours: f32 = configs.iter().map(|c| c.minutes).sum::<f32>() / 60.0;
    println!(
        "{} recordings, {hours:.2} h of traffic in {:.1} s on {jobs} thread{}, {:.1} MB -> {}",
        summaries.len(),
        start.elapsed().as_secs_f64(),
        if jobs == 1 { "" } else { "s" },
        bytes as f64 / 1e6,
        args.out.display()
    );
    let guard: u64 = summaries.iter().map(|s| s.guard_hits).sum();
    if guard > 0 {
        eprintln!("note: the overlap guard acted {guard} times");
    }
    Ok(())
}

fn print_summary(cfg: &SimConfig, s: &SimSummary) {
    let road = match (cfg.ramp, cfg.lane_drop) {
        (Some(_), Some(_)) => "on-ramp and lane drop",
        (Some(_), None) => "on-ramp",
        (None, Some(_)) => "lane drop",
        (None, None) => "no ramp",
    };
    println!(
        "#{:02} {} (seed {}): {} lanes of {:.2} m, {road}, {} sensor; {} vehicles ({} cars, {} trucks), {} lane changes, \
         mean speed {:.1} m/s ({:.0} km/h), {} rows -> {}",
        s.recording,
        s.label,
        cfg.seed,
        cfg.lanes,
        cfg.lane_width,
        cfg.sensor.name(),
        s.vehicles,
        s.cars,
        s.trucks,
        s.lane_changes,
        s.mean_speed,
        s.mean_speed * 3.6,
        s.rows,
        s.files[2].display()
    );
}
