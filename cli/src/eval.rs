//! `lanecast eval`: the paper's metrics for a weights file on recordings or a sample cache.

use std::path::PathBuf;

use anyhow::Context;
use lanecast_data::{extract_samples, highd, ngsim, Sample, SampleCache, SampleConfig, Split};
use lanecast_model::Gimtp;
use lanecast_train::evaluate;

#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub input: ModelOnSamples,
    /// Print one JSON object (keys in the README) instead of the table.
    #[arg(long)]
    pub json: bool,
}

/// Weights and the samples to run them on (`eval` and `plot`).
#[derive(Debug, clap::Args)]
pub struct ModelOnSamples {
    /// Weights file; the shipped default weights when left out.
    #[arg(long)]
    pub weights: Option<PathBuf>,
    #[command(flatten)]
    pub source: SampleSource,
    /// Which split: test, val, train or all.
    #[arg(long, default_value = "test")]
    pub split: String,
}

impl ModelOnSamples {
    /// The model and the split's samples; an empty split is an error.
    pub fn load(&self) -> anyhow::Result<(Gimtp, Vec<Sample>)> {
        let model = load_weights(self.weights.as_ref())?;
        let samples = self.source.load(&self.split)?;
        anyhow::ensure!(!samples.is_empty(), "no {} samples in the given data", self.split);
        Ok((model, samples))
    }
}

/// Where samples come from: exactly one of the three.
#[derive(Debug, Clone, clap::Args)]
#[group(required = true, multiple = false)]
pub struct SampleSource {
    /// Directory of highD recordings.
    #[arg(long)]
    pub highd: Option<PathBuf>,
    /// NGSIM trajectory CSV.
    #[arg(long)]
    pub ngsim: Option<PathBuf>,
    /// Sample cache from `lanecast preprocess`.
    #[arg(long)]
    pub cache: Option<PathBuf>,
}

impl SampleSource {
    /// Every sample of the source whose split is `split` (or all).
    pub fn load(&self, split: &str) -> anyhow::Result<Vec<Sample>> {
        let keep = parse_split(split)?;
        let cfg = SampleConfig::default();
        let recordings = match (&self.highd, &self.ngsim, &self.cache) {
            (Some(dir), _, _) => highd::read_dir(dir, cfg.dt)?,
            (_, Some(file), _) => ngsim::read_file(file, cfg.dt)?,
            (_, _, Some(path)) => {
                let cache = SampleCache::read(path).with_context(|| format!("reading {}", path.display()))?;
                return Ok(cache.samples.into_iter().filter(|s| keep.is_none_or(|k| s.split == k)).collect());
            }
            _ => anyhow::bail!("give --highd DIR, --ngsim FILE or --cache FILE"),
        };
        let samples = recordings.iter().flat_map(|rec| extract_samples(rec, &cfg));
        Ok(samples.filter(|s| keep.is_none_or(|k| s.split == k)).collect())
    }
}

fn parse_split(split: &str) -> anyhow::Result<Option<Split>> {
    Ok(match split {
        "all" => None,
        "train" => Some(Split::Train),
        "val" => Some(Split::Val),
        "test" => Some(Split::Test),
        other => anyhow::bail!("unknown split {other:?}: use test, val, train or all"),
    })
}

/// The weights at `path`, or the shipped default.
pub fn load_weights(path: Option<&PathBuf>) -> anyhow::Result<Gimtp> {
    match path {
        Some(p) => Gimtp::from_file(p).with_context(|| format!("loading weights {}", p.display())),
        None => lanecast_weights::default_model().context("loading the shipped default weights"),
    }
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    let (model, samples) = args.input.load()?;
    let report = evaluate(&model, &samples, 64)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", report.table());
    }
    Ok(())
}
