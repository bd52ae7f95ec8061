//! `lanecast preprocess`: recordings -> vehicle-group samples -> binary cache.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use lanecast_data::preprocess::{preprocess, Options, Source};
use lanecast_data::samples::Balance;
use lanecast_data::{Lateral, Longitudinal, SampleConfig, Split};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Directory with highD recordings (NN_tracks.csv, NN_tracksMeta.csv, NN_recordingMeta.csv).
    #[arg(long, conflicts_with = "ngsim", required_unless_present = "ngsim")]
    highd: Option<PathBuf>,
    /// NGSIM trajectory CSV (US-101 / I-80 layout).
    #[arg(long)]
    ngsim: Option<PathBuf>,
    /// Output cache file (written as FILE.partial and renamed when complete).
    #[arg(long)]
    out: PathBuf,
    /// A target contributes a sample every this many model steps (5 = one per second).
    #[arg(long, default_value_t = 5)]
    stride: usize,
    /// Keep this fraction of the samples, chosen by a fixed hash (subsampling a big corpus).
    #[arg(long, default_value_t = 1.0)]
    keep: f64,
    /// Recordings processed in parallel (default: every core).
    #[arg(long, value_parser = crate::thread_count)]
    jobs: Option<usize>,
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    let source = match (&args.highd, &args.ngsim) {
        (Some(dir), _) => Source::Highd(dir.clone()),
        (None, Some(file)) => Source::Ngsim(file.clone()),
        (None, None) => anyhow::bail!("give --highd DIR or --ngsim FILE"),
    };
    anyhow::ensure!(args.stride > 0, "--stride 0: give a stride of at least 1 model step");
    let jobs = args.jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let opts = Options {
        samples: SampleConfig { stride: args.stride, ..SampleConfig::default() },
        keep: args.keep,
        jobs,
    };
    let start = Instant::now();
    let mut bar = crate::progress::bar("recordings")?;
    let summary =
        preprocess(&source, &args.out, &opts, &mut |done, total| bar.set(done as u64, total as u64))
            .with_context(|| {
                format!("preprocessing {} into {}", source.path().display(), args.out.display())
            })?;
    bar.finish();
    let total_s = start.elapsed().as_secs_f64();
    let h = &summary.header;
    let bytes = std::fs::metadata(&args.out).map_or(0, |m| m.len());
    println!(
        "{} recordings, {} tracks, {} rows, {} samples (T = {}, F = {}, dt = {} s) -> {} ({:.1} MB)",
        summary.recordings,
        summary.tracks,
        summary.rows,
        h.count,
        h.history,
        h.future,
        h.dt,
        args.out.display(),
        bytes as f64 / 1e6
    );
    print_balance(&summary.balance);
    println!(
        "throughput: {:.0} rows/s end to end ({total_s:.2} s, {jobs} threads)",
        summary.rows as f64 / total_s.max(1e-9)
    );
    Ok(())
}

fn print_balance(b: &Balance) {
    let pct = |n: u64, total: u64| 100.0 * n as f64 / total.max(1) as f64;
    let samples = b.samples();
    let splits: Vec<String> = Split::ALL
        .iter()
        .map(|s| {
            format!("{} {} ({:.1}%)", s.name(), b.split[*s as usize], pct(b.split[*s as usize], samples))
        })
        .collect();
    println!("split: {}", splits.join(", "));
    let steps: u64 = b.lateral.iter().sum();
    let lat: Vec<String> = Lateral::ALL
        .iter()
        .map(|l| {
            format!("{} {} ({:.2}%)", l.name(), b.lateral[*l as usize], pct(b.lateral[*l as usize], steps))
        })
        .collect();
    println!("lateral (future steps): {}", lat.join(", "));
    let lon: Vec<String> = Longitudinal::ALL
        .iter()
        .map(|l| {
            let n = b.longitudinal[*l as usize];
            format!("{} {} ({:.2}%)", l.name(), n, pct(n, steps))
        })
        .collect();
    println!("longitudinal (future steps): {}", lon.join(", "));
}
