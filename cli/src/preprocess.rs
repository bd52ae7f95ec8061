//! `lanecast preprocess`: recordings -> vehicle-group samples -> binary cache.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use lanecast_data::samples::Balance;
use lanecast_data::{for_each_sample, highd, ngsim, CacheWriter, Lateral, Longitudinal, SampleConfig, Split};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Directory with highD recordings (NN_tracks.csv, NN_tracksMeta.csv, NN_recordingMeta.csv).
    #[arg(long, conflicts_with = "ngsim", required_unless_present = "ngsim")]
    highd: Option<PathBuf>,
    /// NGSIM trajectory CSV (US-101 / I-80 layout).
    #[arg(long)]
    ngsim: Option<PathBuf>,
    /// Output cache file.
    #[arg(long)]
    out: PathBuf,
    /// A target contributes a sample every this many model steps (5 = one per second).
    #[arg(long, default_value_t = 5)]
    stride: usize,
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    let cfg = SampleConfig { stride: args.stride.max(1), ..SampleConfig::default() };
    let start = Instant::now();
    let recordings = match (&args.highd, &args.ngsim) {
        (Some(dir), _) => highd::read_dir(dir, cfg.dt)?,
        (None, Some(file)) => ngsim::read_file(file, cfg.dt)?,
        (None, None) => anyhow::bail!("give --highd DIR or --ngsim FILE"),
    };
    let read_s = start.elapsed().as_secs_f64();
    let rows: u64 = recordings.iter().map(|r| r.source_rows).sum();
    let mut writer =
        CacheWriter::create(&args.out, &cfg).with_context(|| format!("creating {}", args.out.display()))?;
    let mut balance = Balance::default();
    for rec in &recordings {
        for_each_sample(rec, &cfg, |sample| {
            balance.add(&sample);
            writer.push(&sample)
        })?;
    }
    let header = writer.finish()?;
    let total_s = start.elapsed().as_secs_f64();
    println!(
        "{} recordings, {} rows read in {read_s:.2} s, {} samples (T = {}, F = {}, dt = {} s) -> {}",
        recordings.len(),
        rows,
        header.count,
        header.history,
        header.future,
        header.dt,
        args.out.display()
    );
    print_balance(&balance);
    println!("throughput: {:.0} rows/s end to end ({total_s:.2} s)", rows as f64 / total_s.max(1e-9));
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
