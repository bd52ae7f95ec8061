//! `lanecast calibrate`: fit the sigma temperature on held-out samples and write weights with
//! it folded in.

use std::path::PathBuf;

use anyhow::Context;
use lanecast_train::calibrate::{fit_sigma_scale, Objective};

use crate::eval::{load_weights, SampleSource};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Weights to calibrate; the shipped default weights when left out.
    #[arg(long)]
    pub weights: Option<PathBuf>,
    #[command(flatten)]
    pub source: SampleSource,
    /// Which split to fit on: val (the default; never the test split you report), train or all.
    #[arg(long, default_value = "val")]
    pub split: String,
    /// `nll`: the smallest mean NLL (heavy tails then widen every ellipse); `coverage`: the
    /// nominal share of steps inside the 1-sigma ellipse.
    #[arg(long, default_value = "nll")]
    pub objective: Objective,
    /// Where to write the calibrated weights.
    #[arg(long)]
    pub out: PathBuf,
    /// Print the fit as JSON.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.split != "test",
        "fit the sigma scale on val (or train) samples, not on the test split"
    );
    let model = load_weights(args.weights.as_ref())?;
    let samples = args.source.load(&args.split, model.config())?;
    anyhow::ensure!(!samples.is_empty(), "no {} samples in the given data", args.split);
    let fit = fit_sigma_scale(&model, &samples, 64, args.objective)?;
    let calibrated = model.with_sigma_scale(fit.scale as f32)?;
    calibrated
        .save(&args.out, calibrated.provenance())
        .with_context(|| format!("writing {}", args.out.display()))?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&fit)?);
    } else {
        println!(
            "sigma scale {:.3} from {} future steps of {} {} samples: fused NLL {:.3} -> {:.3} nats/step, inside 1 sigma {:.3} -> {:.3} (nominal 0.393); wrote {}",
            fit.scale,
            fit.steps,
            samples.len(),
            args.split,
            fit.nll_before,
            fit.nll_after,
            fit.coverage_1sigma_before,
            fit.coverage_1sigma_after,
            args.out.display()
        );
    }
    Ok(())
}
