//! `lanecast simulate`: a recording in the highD layout from the built-in simulator.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use lanecast_data::sim::{simulate, SimConfig};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Output directory (gets NN_tracks.csv, NN_tracksMeta.csv, NN_recordingMeta.csv).
    #[arg(long)]
    out: PathBuf,
    /// Recorded minutes.
    #[arg(long, default_value_t = 10.0)]
    minutes: f32,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Main lanes per direction.
    #[arg(long, default_value_t = 3)]
    lanes: usize,
    /// Inflow in vehicles per hour per main lane; the on-ramp merge is the bottleneck, higher
    /// flow gives longer, more oscillating congestion upstream of it.
    #[arg(long, default_value_t = 1200.0)]
    flow: f32,
    /// Vehicles per hour from the on-ramp, per direction.
    #[arg(long, default_value_t = 450.0)]
    ramp_flow: f32,
    /// Recording id, the NN of the file names.
    #[arg(long, default_value_t = 1)]
    recording: u32,
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    let cfg = SimConfig {
        minutes: args.minutes,
        seed: args.seed,
        lanes: args.lanes,
        flow: args.flow,
        ramp_flow: args.ramp_flow,
        recording: args.recording,
        ..SimConfig::default()
    };
    let bar = ProgressBar::new(1);
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {percent:>3}% simulated {msg} ETA {eta}")
            .context("progress bar template")?,
    );
    let start = Instant::now();
    let summary = simulate(&cfg, &args.out, &mut |done, total| {
        bar.set_length(total);
        bar.set_position(done);
        bar.set_message(format!("{:.0} s", done as f64 / 25.0));
    })
    .with_context(|| format!("simulating into {}", args.out.display()))?;
    bar.finish_and_clear();
    println!(
        "{} vehicles ({} cars, {} trucks), {} lane changes, mean speed {:.1} m/s ({:.0} km/h), {} rows in {:.2} s -> {}",
        summary.vehicles,
        summary.cars,
        summary.trucks,
        summary.lane_changes,
        summary.mean_speed,
        summary.mean_speed * 3.6,
        summary.rows,
        start.elapsed().as_secs_f64(),
        summary.files[2].display()
    );
    if summary.guard_hits > 0 {
        eprintln!("note: the overlap guard acted {} times", summary.guard_hits);
    }
    Ok(())
}
