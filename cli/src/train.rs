//! `lanecast train`: GIMTP on a sample cache, checkpoints and a CSV log in `--out`.

use std::collections::BTreeMap;
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use lanecast_data::{DataError, MappedCache, Sample, Split};
use lanecast_model::{GimtpConfig, LossConfig};
use lanecast_train::trainer::files;
use lanecast_train::{train, CacheView, SampleSource, TrainEvent, TrainOptions, TrainSummary};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Sample cache written by `lanecast preprocess`.
    #[arg(long)]
    pub cache: PathBuf,
    /// Output directory: best.safetensors, last.safetensors, state.safetensors, train_log.csv.
    #[arg(long, default_value = "runs/train")]
    pub out: PathBuf,
    #[command(flatten)]
    pub model: ModelArgs,
    #[command(flatten)]
    pub schedule: ScheduleArgs,
    /// Continue the run in OUT from its last finished epoch (OUT/state.safetensors: weights,
    /// optimiser moments, schedule and best score); an error when there is none.
    #[arg(long)]
    pub resume: bool,
    /// Start from these weights instead of a seeded initialisation (fine-tuning, e.g. the
    /// shipped weights on recorded data): their parameters, feature statistics and log-sigma
    /// clamps, with a fresh optimiser. `--preset` and `--ablation` must name the same network.
    #[arg(long, value_name = "WEIGHTS")]
    pub init: Option<PathBuf>,
}

/// Which network to train.
#[derive(Debug, Clone, clap::Args)]
pub struct ModelArgs {
    /// Size preset: `small` (two cores), `mid` or `paper` (Table I).
    #[arg(long, default_value = "small")]
    pub preset: String,
    /// Ablation of Table III: `plain-gcn`, `no-future-encoder` or `no-feature-fusion`.
    #[arg(long)]
    pub ablation: Option<String>,
    /// Floor of the predicted log-sigma (metres; the preset's is -4, sigma 0.018 m): a higher
    /// floor bounds how overconfident a prediction can be.
    #[arg(long, allow_negative_numbers = true)]
    pub log_sigma_min: Option<f32>,
    /// Give the encoders each node's history roughness as one more input (model/README.md).
    /// With `--init` weights that lack it, its weights start at zero.
    #[arg(long)]
    pub roughness_input: bool,
}

/// How to train it.
#[derive(Debug, Clone, clap::Args)]
pub struct ScheduleArgs {
    #[arg(long, default_value_t = 20, value_parser = crate::at_least_one)]
    pub epochs: usize,
    #[arg(long, default_value_t = 64, value_parser = crate::at_least_one)]
    pub batch: usize,
    /// Adam's learning rate (the paper's is 0.01: too high for the profile corpus).
    #[arg(long, default_value_t = TrainOptions::default().learning_rate, value_parser = positive)]
    pub lr: f64,
    /// Learning-rate factor per epoch (the paper's is 0.95), above 0 and at most 1.
    #[arg(long, default_value_t = TrainOptions::default().lr_decay, value_parser = decay)]
    pub lr_decay: f64,
    /// Global gradient-norm limit.
    #[arg(long, default_value_t = 5.0, value_parser = positive)]
    pub clip: f64,
    /// Epochs of MSE before switching to the NLL (eq. 36).
    #[arg(long, default_value_t = LossConfig::default().mse_warmup_epochs)]
    pub mse_epochs: usize,
    /// Weight of the penalty on bends along the horizon of the per-step parameters (fusion
    /// weights, time maps): keeps neighbouring future steps alike (model/README.md); 0 is off.
    #[arg(long, default_value_t = LossConfig::default().horizon_smoothness, value_parser = non_negative)]
    pub horizon_smoothness: f32,
    /// Weight of the intention cross-entropy (alpha of eq. 36; the paper's is 0.2). When few
    /// future steps are lane changes, a small weight lets the classifier settle on keep-lane.
    #[arg(long, default_value_t = LossConfig::default().alpha, value_parser = non_negative)]
    pub intention_weight: f32,
    /// Weights of the lateral classes keep,left,right in the intention cross-entropy, e.g.
    /// 1,8,8 when lane changes are rare; the saved weights have them taken back out of the
    /// classifier (logit adjustment), so its probabilities keep the data's prior.
    #[arg(long, value_name = "K,L,R", value_parser = lateral_weights, default_value = "1,1,1")]
    pub lateral_weights: [f32; 3],
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Use at most this many training samples (the first ones after a seeded shuffle).
    #[arg(long, value_parser = crate::at_least_one)]
    pub max_samples: Option<usize>,
    /// Train each epoch on a fresh seeded draw of this many training samples (subsampling).
    #[arg(long, value_parser = crate::at_least_one)]
    pub samples_per_epoch: Option<usize>,
}

fn real<T: std::str::FromStr + Into<f64> + Copy>(
    text: &str,
    ok: impl Fn(f64) -> bool,
    what: &str,
) -> Result<T, String> {
    match text.parse::<T>() {
        Ok(v) if v.into().is_finite() && ok(v.into()) => Ok(v),
        _ => Err(format!("give a finite number {what}")),
    }
}

fn positive(text: &str) -> Result<f64, String> {
    real(text, |v| v > 0.0, "above 0")
}

fn decay(text: &str) -> Result<f64, String> {
    real(text, |v| v > 0.0 && v <= 1.0, "above 0 and at most 1")
}

fn non_negative(text: &str) -> Result<f32, String> {
    real(text, |v| v >= 0.0, "of at least 0")
}

fn lateral_weights(text: &str) -> Result<[f32; 3], String> {
    let w: Vec<f32> = text.split(',').filter_map(|v| v.trim().parse().ok()).collect();
    match w[..] {
        [k, l, r] if w.iter().all(|w| w.is_finite() && *w > 0.0) => Ok([k, l, r]),
        _ => Err(format!("{text:?}: give three positive numbers keep,left,right, e.g. 1,8,8")),
    }
}

impl ModelArgs {
    pub fn config(&self) -> anyhow::Result<GimtpConfig> {
        let mut cfg = GimtpConfig::preset(&self.preset)
            .with_context(|| format!("unknown preset {:?}: use small, mid or paper", self.preset))?;
        match self.ablation.as_deref() {
            None => {}
            Some("plain-gcn") => cfg.plain_gcn = true,
            Some("no-future-encoder") => cfg.no_future_encoder = true,
            Some("no-feature-fusion") => cfg.no_feature_fusion = true,
            Some(other) => {
                anyhow::bail!(
                    "unknown ablation {other:?}: use plain-gcn, no-future-encoder or no-feature-fusion"
                )
            }
        }
        cfg.roughness_input = self.roughness_input;
        if let Some(lo) = self.log_sigma_min {
            cfg.log_sigma_min = lo;
        }
        cfg.validate().context("--log-sigma-min")?;
        Ok(cfg)
    }
}

/// Trains on the mapped cache: a batch's samples are decoded when it needs them, so the
/// process holds a batch, not the corpus.
pub fn run(args: &Args) -> anyhow::Result<()> {
    let reading = || format!("reading {}", args.cache.display());
    let cache = MappedCache::open(&args.cache).with_context(reading)?;
    let cfg = args.model.config()?;
    crate::eval::check_cache_fits(&cache.header(), &cfg, &args.cache)?;
    let (train_set, val) = split_mapped(&cache, &args.schedule).with_context(reading)?;
    println!(
        "{} training and {} validation samples; {} preset",
        train_set.len(),
        val.len(),
        args.model.preset
    );
    let opts = TrainOptions {
        init: args.init.clone(),
        ..options(
            &args.schedule,
            args.out.clone(),
            args.resume,
            provenance(&args.cache, &args.model, &args.schedule),
        )
    };
    let summary = train_with_progress(&cfg, &train_set, &val, &opts)?;
    report_end(&summary, &opts)
}

/// Trains with a line per finished epoch on stdout (terminal or not), a bar within the epoch
/// on a terminal (stderr), and Ctrl-C (or SIGTERM) stopping the run between two batches.
pub fn train_with_progress(
    cfg: &GimtpConfig,
    train_set: &(impl SampleSource + ?Sized),
    val: &(impl SampleSource + ?Sized),
    opts: &TrainOptions,
) -> anyhow::Result<TrainSummary> {
    let interrupt = crate::interrupt::Interrupt::catch()?;
    let bar = ProgressBar::new(0);
    bar.set_style(
        ProgressStyle::with_template("epoch {prefix} [{bar:30}] {pos}/{len} {msg} eta {eta}")
            .context("progress bar template")?,
    );
    let mut observe = |event: TrainEvent| {
        match event {
            TrainEvent::Started { first_epoch, epochs, samples_per_epoch } if first_epoch > 0 => {
                println!("resuming after epoch {} of {epochs} ({samples_per_epoch} samples per epoch)", first_epoch - 1);
            }
            TrainEvent::Started { .. } => {}
            TrainEvent::Batch { epoch, done, total, mean_loss } => {
                bar.set_prefix(epoch.to_string());
                bar.set_length(total as u64);
                bar.set_position(done as u64);
                bar.set_message(format!("loss {mean_loss:.3}"));
            }
            TrainEvent::Epoch(e) => bar.suspend(|| {
                println!(
                    "epoch {:>3} {:<4} loss {:>8.4}  val RMSE fused mean {:.3} m, last {:.3} m, NLL {:.3}, lateral acc {:.3}  ({:.0} s){}",
                    e.epoch, e.stage, e.train_loss, e.val_rmse_fused_mean, e.val_rmse_fused_last, e.val_nll,
                    e.val_lateral_accuracy, e.seconds, if e.best { "  best" } else { "" }
                );
            }),
        }
        if interrupt.requested() {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    };
    let summary = train(cfg, train_set, val, opts, &mut observe);
    bar.finish_and_clear();
    Ok(summary?)
}

/// The closing lines: where the best weights are, or what an interruption left behind (and a
/// non-zero exit for it).
pub fn report_end(summary: &TrainSummary, opts: &TrainOptions) -> anyhow::Result<()> {
    let out = opts.out_dir.display();
    let best = summary.best.map_or("no best checkpoint yet".to_string(), |b| {
        format!(
            "best epoch {} (val RMSE fused mean {:.3} m) in {}",
            b.epoch,
            b.val_rmse_fused_mean,
            summary.best_path.display()
        )
    });
    match summary.interrupted {
        None => {
            println!("{best} ({:.0} s in all)", summary.seconds);
            Ok(())
        }
        Some(epoch) => {
            let (saved, next) = match summary.epochs_done {
                0 => ("nothing was saved: no epoch had finished".to_string(), "start again without --resume"),
                n => (
                    format!(
                        "saved: epoch {} in {out}/{} (weights) and {out}/{} (resume point), {best}",
                        n - 1,
                        files::LAST,
                        files::STATE
                    ),
                    "continue with the same command and --resume",
                ),
            };
            anyhow::bail!("interrupted during epoch {epoch}, which is lost; {saved}; {next}")
        }
    }
}

/// Train and validation samples of a cache, the training part capped by `--max-samples`.
pub fn split_for_training(samples: Vec<Sample>, schedule: &ScheduleArgs) -> (Vec<Sample>, Vec<Sample>) {
    let (mut train_set, rest): (Vec<_>, Vec<_>) = samples.into_iter().partition(|s| s.split == Split::Train);
    let val: Vec<_> = rest.into_iter().filter(|s| s.split == Split::Val).collect();
    cap_training_set(&mut train_set, schedule);
    (train_set, val)
}

/// [`split_for_training`] of a mapped cache: the same samples in the same order, as views.
pub fn split_mapped<'a>(
    cache: &'a MappedCache,
    schedule: &ScheduleArgs,
) -> Result<(CacheView<'a>, CacheView<'a>), DataError> {
    let mut train_set = cache.indices(Split::Train)?;
    cap_training_set(&mut train_set, schedule);
    Ok((CacheView::new(cache, train_set), CacheView::new(cache, cache.indices(Split::Val)?)))
}

/// `--max-samples`: the first ones after a seeded shuffle. A shuffle's permutation depends
/// only on the length and the seed, so samples and their record indices end up alike.
fn cap_training_set<T>(train_set: &mut Vec<T>, schedule: &ScheduleArgs) {
    use rand::{seq::SliceRandom, SeedableRng};
    if let Some(max) = schedule.max_samples {
        train_set.shuffle(&mut rand::rngs::StdRng::seed_from_u64(schedule.seed));
        train_set.truncate(max);
    }
}

pub fn options(
    s: &ScheduleArgs,
    out_dir: PathBuf,
    resume: bool,
    provenance: BTreeMap<String, String>,
) -> TrainOptions {
    TrainOptions {
        epochs: s.epochs,
        batch_size: s.batch,
        learning_rate: s.lr,
        lr_decay: s.lr_decay,
        clip_norm: s.clip,
        loss: LossConfig {
            mse_warmup_epochs: s.mse_epochs,
            horizon_smoothness: s.horizon_smoothness,
            alpha: s.intention_weight,
            lateral_weights: s.lateral_weights,
            ..LossConfig::default()
        },
        seed: s.seed,
        samples_per_epoch: s.samples_per_epoch,
        out_dir,
        resume,
        init: None,
        provenance,
    }
}

/// What a checkpoint records about how it was made (`train` and `ablate`).
pub fn provenance(cache: &Path, model: &ModelArgs, schedule: &ScheduleArgs) -> BTreeMap<String, String> {
    let mut p = BTreeMap::new();
    p.insert("data".into(), cache.display().to_string());
    p.insert("preset".into(), model.preset.clone());
    p.insert("ablation".into(), model.ablation.clone().unwrap_or_else(|| "none".into()));
    p.insert("max_samples".into(), schedule.max_samples.map_or("all".into(), |m| m.to_string()));
    if let Some(commit) = git_commit() {
        p.insert("commit".into(), commit);
    }
    p
}

fn git_commit() -> Option<String> {
    let out = std::process::Command::new("git").args(["rev-parse", "--short", "HEAD"]).output().ok()?;
    out.status.success().then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}
