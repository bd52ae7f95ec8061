//! `lanecast ablate`: Table III. The full model and its three ablations trained on the same
//! samples with the same seed and schedule, scored on the same held-out samples.

use std::path::{Path, PathBuf};

use anyhow::Context;
use lanecast_data::{extract_samples, highd, Sample, SampleCache, SampleConfig, Split};
use lanecast_model::Gimtp;
use lanecast_train::{evaluate, EvalReport};
use serde::Serialize;

use crate::train::{
    options, provenance, report_end, split_for_training, train_with_progress, ModelArgs, ScheduleArgs,
};

/// The variants of Table III: (name, `--ablation` value).
const VARIANTS: [(&str, Option<&str>); 4] = [
    ("GIMTP w/o DGCN", Some("plain-gcn")),
    ("GIMTP w/o FG", Some("no-future-encoder")),
    ("GIMTP w/o FF", Some("no-feature-fusion")),
    ("GIMTP", None),
];

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Sample cache to train on (its train and val splits).
    #[arg(long)]
    pub cache: PathBuf,
    /// Score on this highD recording directory instead of the cache's test split.
    #[arg(long)]
    pub test_highd: Option<PathBuf>,
    /// One sub-directory per variant, plus ablation.md and ablation.json.
    #[arg(long, default_value = "runs/ablate")]
    pub out: PathBuf,
    /// Size preset of every variant.
    #[arg(long, default_value = "small")]
    pub preset: String,
    #[command(flatten)]
    pub schedule: ScheduleArgs,
    /// Continue each variant from its last checkpoint.
    #[arg(long)]
    pub resume: bool,
}

/// One row of the table.
#[derive(Debug, Serialize)]
struct Row {
    variant: String,
    ablation: String,
    parameters: usize,
    best_epoch: usize,
    train_seconds: f64,
    report: EvalReport,
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    let cache =
        SampleCache::read(&args.cache).with_context(|| format!("reading {}", args.cache.display()))?;
    let test = test_samples(args, &cache.samples)?;
    let (train_set, val) = split_for_training(cache.samples, &args.schedule);
    println!(
        "{} training, {} validation and {} test samples; {} preset, seed {}",
        train_set.len(),
        val.len(),
        test.len(),
        args.preset,
        args.schedule.seed
    );
    let mut rows = Vec::new();
    for (name, ablation) in VARIANTS {
        rows.push(run_variant(args, name, ablation, &train_set, &val, &test)?);
    }
    let table = markdown(&rows);
    print!("\n{table}");
    std::fs::write(args.out.join("ablation.md"), &table)?;
    std::fs::write(args.out.join("ablation.json"), serde_json::to_string_pretty(&rows)?)?;
    println!("\nwritten {}", args.out.join("ablation.{md,json}").display());
    Ok(())
}

fn test_samples(args: &Args, cached: &[Sample]) -> anyhow::Result<Vec<Sample>> {
    let samples: Vec<Sample> = match &args.test_highd {
        Some(dir) => {
            let cfg = SampleConfig::default();
            let recordings =
                highd::read_dir(dir, cfg.dt).with_context(|| format!("reading {}", dir.display()))?;
            recordings.iter().flat_map(|r| extract_samples(r, &cfg)).collect()
        }
        None => cached.iter().filter(|s| s.split == Split::Test).cloned().collect(),
    };
    anyhow::ensure!(!samples.is_empty(), "no test samples");
    Ok(samples)
}

fn run_variant(
    args: &Args,
    name: &str,
    ablation: Option<&str>,
    train_set: &[Sample],
    val: &[Sample],
    test: &[Sample],
) -> anyhow::Result<Row> {
    let tag = ablation.unwrap_or("full");
    let model_args = ModelArgs {
        preset: args.preset.clone(),
        ablation: ablation.map(String::from),
        log_sigma_min: None,
        roughness_input: false,
    };
    let cfg = model_args.config()?;
    println!("\n== {name} ({tag})");
    let provenance = provenance(&args.cache, &model_args, &args.schedule);
    let opts = options(&args.schedule, args.out.join(tag), args.resume, provenance);
    let summary =
        train_with_progress(&cfg, train_set, val, &opts).with_context(|| format!("training {name}"))?;
    report_end(&summary, &opts)?;
    let model = load(&summary.best_path)?;
    let report = evaluate(&model, test, 64)?;
    let best_epoch = summary.best.map_or(0, |b| b.epoch);
    println!(
        "{name}: best epoch {}, {:.0} s, RMSE 5 s {:.2} m",
        best_epoch,
        summary.seconds,
        report.rmse_best_mode.last().copied().unwrap_or(f64::NAN)
    );
    Ok(Row {
        variant: name.to_string(),
        ablation: tag.to_string(),
        parameters: model.parameter_count(),
        best_epoch,
        train_seconds: summary.seconds,
        report,
    })
}

fn load(path: &Path) -> anyhow::Result<Gimtp> {
    Gimtp::from_file(path).with_context(|| format!("loading {}", path.display()))
}

/// Table III's layout: one column per variant, one row per horizon (RMSE of the most probable
/// mode), then the other metrics; constant velocity on the same samples as the last column.
fn markdown(rows: &[Row]) -> String {
    let Some(first) = rows.first() else { return String::new() };
    let mut out = format!("| {} test samples |", first.report.samples);
    rows.iter().for_each(|r| out += &format!(" {} |", r.variant));
    out += " constant velocity |\n|---|";
    out += &"---|".repeat(rows.len() + 1);
    for (h, s) in first.report.horizon_s.iter().enumerate() {
        out += &format!("\n| RMSE {s:.0} s (m) |");
        rows.iter().for_each(|r| out += &format!(" {:.2} |", r.report.rmse_best_mode[h]));
        out += &format!(" {:.2} |", first.report.rmse_constant_velocity[h]);
    }
    let metric = |out: &mut String, name: &str, f: &dyn Fn(&Row) -> String| {
        *out += &format!("\n| {name} |");
        rows.iter().for_each(|r| *out += &format!(" {} |", f(r)));
        *out += " |";
    };
    metric(&mut out, "fused RMSE 5 s (m)", &|r| {
        format!("{:.2}", r.report.rmse_fused.last().unwrap_or(&f64::NAN))
    });
    metric(&mut out, "NLL (nats/step)", &|r| format!("{:.2}", r.report.nll));
    metric(&mut out, "lateral accuracy", &|r| format!("{:.3}", r.report.lateral_accuracy));
    metric(&mut out, "longitudinal accuracy", &|r| format!("{:.3}", r.report.longitudinal_accuracy));
    metric(&mut out, "parameters", &|r| r.parameters.to_string());
    metric(&mut out, "training time (s)", &|r| format!("{:.0}", r.train_seconds));
    out + "\n"
}
