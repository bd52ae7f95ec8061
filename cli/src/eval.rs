//! `lanecast eval`: the paper's metrics and the suite's for a weights file, on one source of
//! samples or (`--suite`) on every simulated test set plus the recorded data given.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use lanecast_data::{
    extract_samples, highd, ngsim, CacheHeader, Recording, Sample, SampleCache, SampleConfig, Split,
};
use lanecast_model::{Gimtp, GimtpConfig};
use lanecast_train::suite::{run_suite, simulated_sets, EvalSet, SetSource};
use lanecast_train::{evaluate, evaluate_recordings, EvalOptions};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Weights file; the shipped default weights when left out.
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// The evaluation suite: every simulated test set (seeds no training uses) plus each
    /// `--highd` directory and `--ngsim` file given, all of their samples.
    #[arg(long)]
    pub suite: bool,
    /// Directory of highD recordings (with `--suite` it may be repeated).
    #[arg(long)]
    pub highd: Vec<PathBuf>,
    /// NGSIM trajectory CSV (with `--suite` it may be repeated).
    #[arg(long)]
    pub ngsim: Vec<PathBuf>,
    /// Sample cache from `lanecast preprocess` (not with `--suite`: the suite needs recordings).
    #[arg(long, conflicts_with = "suite")]
    pub cache: Option<PathBuf>,
    /// Which split of a single source: test, val, train or all (the suite uses all).
    #[arg(long, default_value = "test")]
    pub split: String,
    /// Minutes of each simulated suite set.
    #[arg(long, default_value_t = 10.0)]
    pub minutes: f32,
    /// Only these simulated suite sets (comma-separated names; `none` for the recorded sets only).
    #[arg(long, value_delimiter = ',')]
    pub sets: Vec<String>,
    /// Worker threads predicting in parallel (candle itself runs single-threaded in each).
    #[arg(long, default_value_t = 2, value_parser = crate::thread_count)]
    pub threads: usize,
    /// Print JSON (keys in the README) instead of the table.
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
        let samples = self.source.load(&self.split, model.config())?;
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
    /// Every sample of the source whose split is `split` (or all), for a model of `model`.
    pub fn load(&self, split: &str, model: &GimtpConfig) -> anyhow::Result<Vec<Sample>> {
        let keep = parse_split(split)?;
        let cfg = SampleConfig::default();
        let recordings = match (&self.highd, &self.ngsim, &self.cache) {
            (Some(dir), _, _) => highd::read_dir(dir, cfg.dt)?,
            (_, Some(file), _) => ngsim::read_file(file, cfg.dt)?,
            (_, _, Some(path)) => {
                let cache = SampleCache::read(path).with_context(|| format!("reading {}", path.display()))?;
                check_cache_fits(&cache.header, model, path)?;
                return Ok(cache.samples.into_iter().filter(|s| keep.is_none_or(|k| s.split == k)).collect());
            }
            _ => anyhow::bail!("give --highd DIR, --ngsim FILE or --cache FILE"),
        };
        let samples = recordings.iter().flat_map(|rec| extract_samples(rec, &cfg));
        Ok(samples.filter(|s| keep.is_none_or(|k| s.split == k)).collect())
    }
}

/// A cache made for another horizon or rate is refused by name before any sample is fed to
/// the model (its samples would fail one by one, without the file's name).
pub fn check_cache_fits(header: &CacheHeader, cfg: &GimtpConfig, path: &Path) -> anyhow::Result<()> {
    let fits = header.history as usize == cfg.t_hist
        && header.future as usize == cfg.f_fut
        && (header.dt - cfg.dt).abs() <= 1e-6 * cfg.dt;
    anyhow::ensure!(
        fits,
        "{}: its samples have {} history and {} future steps of {} s, the model needs {} and {} of {} s",
        path.display(),
        header.history,
        header.future,
        header.dt,
        cfg.t_hist,
        cfg.f_fut,
        cfg.dt
    );
    Ok(())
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
    lanecast_model::force_single_thread();
    let model = load_weights(args.weights.as_ref())?;
    let weights = args.weights.as_ref().map_or("shipped default".to_string(), |p| p.display().to_string());
    let opts = EvalOptions { batch_size: 64, threads: args.threads.max(1), split: None };
    if args.suite {
        return run_suite_command(args, &model, &weights, &opts);
    }
    let cfg = SampleConfig::default();
    let keep = parse_split(&args.split)?;
    let report = match (args.highd.as_slice(), args.ngsim.as_slice(), &args.cache) {
        ([dir], [], None) => recordings_report(&model, highd::read_dir(dir, cfg.dt)?, keep, &opts)?,
        ([], [file], None) => recordings_report(&model, ngsim::read_file(file, cfg.dt)?, keep, &opts)?,
        ([], [], Some(path)) => {
            let cache = SampleCache::read(path).with_context(|| format!("reading {}", path.display()))?;
            check_cache_fits(&cache.header, model.config(), path)?;
            let samples: Vec<Sample> =
                cache.samples.into_iter().filter(|s| keep.is_none_or(|k| s.split == k)).collect();
            anyhow::ensure!(!samples.is_empty(), "no {} samples in {}", args.split, path.display());
            evaluate(&model, &samples, opts.batch_size)?
        }
        _ => anyhow::bail!("give exactly one of --highd DIR, --ngsim FILE, --cache FILE (or --suite)"),
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", report.table());
    }
    Ok(())
}

fn recordings_report(
    model: &Gimtp,
    recordings: Vec<Recording>,
    split: Option<Split>,
    opts: &EvalOptions,
) -> anyhow::Result<lanecast_train::EvalReport> {
    let opts = EvalOptions { split, ..opts.clone() };
    let report = evaluate_recordings(model, &recordings, &SampleConfig::default(), &opts)?;
    anyhow::ensure!(report.samples > 0, "no samples of the requested split in the given data");
    Ok(report)
}

/// The suite's sets: the simulated ones chosen by `--sets`, then every recorded source given.
fn suite_sets(args: &Args) -> anyhow::Result<Vec<EvalSet>> {
    let all = simulated_sets(args.minutes);
    let mut sets: Vec<EvalSet> = match args.sets.as_slice() {
        [] => all,
        [none] if none == "none" => Vec::new(),
        names => names
            .iter()
            .map(|n| {
                all.iter().find(|s| &s.name == n).cloned().with_context(|| {
                    let known: Vec<&str> = all.iter().map(|s| s.name.as_str()).collect();
                    format!("unknown simulated set {n:?}: known are {}", known.join(", "))
                })
            })
            .collect::<anyhow::Result<_>>()?,
    };
    let highd = distinct_names(&args.highd);
    sets.extend(
        args.highd
            .iter()
            .zip(highd)
            .map(|(p, name)| EvalSet { name: format!("highd-{name}"), source: SetSource::Highd(p.clone()) }),
    );
    let ngsim = distinct_names(&args.ngsim);
    sets.extend(
        args.ngsim
            .iter()
            .zip(ngsim)
            .map(|(p, name)| EvalSet { name: format!("ngsim-{name}"), source: SetSource::Ngsim(p.clone()) }),
    );
    anyhow::ensure!(!sets.is_empty(), "the suite has no sets: drop `--sets none` or give --highd / --ngsim");
    Ok(sets)
}

fn run_suite_command(args: &Args, model: &Gimtp, weights: &str, opts: &EvalOptions) -> anyhow::Result<()> {
    let sets = suite_sets(args)?;
    let scratch = std::env::temp_dir().join(format!("lanecast-suite-{}", std::process::id()));
    let started = Instant::now();
    let report = run_suite(model, weights, &sets, opts, &scratch, |set| {
        eprintln!("[{:>5.0} s] {}", started.elapsed().as_secs_f64(), set.name);
    });
    let _ = std::fs::remove_dir_all(&scratch);
    let report = report?;
    eprintln!("[{:>5.0} s] done ({} sets)", started.elapsed().as_secs_f64(), report.sets.len());
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!("weights: {weights}\n");
        print!("{}", report.table());
        for s in &report.sets {
            println!("\n## {} ({})\n{}", s.name, s.source, s.report.table());
        }
    }
    Ok(())
}

/// Names for the given paths: the file stem, with as many parent directories in front as it takes
/// to tell the paths apart (`a/highd` and `b/highd` become `a/highd` and `b/highd`, not two
/// `highd`).
fn distinct_names(paths: &[PathBuf]) -> Vec<String> {
    let parts: Vec<Vec<String>> = paths
        .iter()
        .map(|p| {
            let mut v: Vec<String> =
                p.parent().into_iter().flat_map(|d| d.iter()).map(|c| c.to_string_lossy().into()).collect();
            v.push(p.file_stem().map_or("data".into(), |s| s.to_string_lossy().into()));
            v
        })
        .collect();
    let name = |v: &Vec<String>, depth: usize| v[v.len().saturating_sub(depth)..].join("/");
    let longest = parts.iter().map(Vec::len).max().unwrap_or(1);
    let depth = (1..=longest)
        .find(|&d| {
            let names: std::collections::HashSet<String> = parts.iter().map(|v| name(v, d)).collect();
            names.len() == parts.len()
        })
        .unwrap_or(longest);
    parts.iter().map(|v| name(v, depth)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn set_names_tell_the_paths_apart() {
        let p = |s: &str| PathBuf::from(s);
        let names =
            distinct_names(&[p("/x/onramp-free/highd"), p("/x/lanedrop/highd"), p("/y/lanedrop/highd")]);
        assert_eq!(names, ["x/onramp-free/highd", "x/lanedrop/highd", "y/lanedrop/highd"]);
        assert_eq!(distinct_names(&[p("/d/us101.csv"), p("/d/i80.csv")]), ["us101", "i80"]);
        assert_eq!(distinct_names(&[p("/a/highd"), p("/b/highd")]), ["a/highd", "b/highd"]);
    }
}
