//! `lanecast train`: the two-stage schedule of eq. 36 with Adam, per-epoch learning-rate
//! decay, gradient-norm clipping and teacher forcing of the true intentions; resumable to the
//! optimiser step (see [`crate::checkpoint`] for what the output directory holds).

use std::collections::BTreeMap;
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::time::Instant;

use candle_core::backprop::GradStore;
use candle_nn::VarMap;
use lanecast_data::DataError;
use lanecast_model::config::fnv1a64;
use lanecast_model::loss::{loss_parts_weighted, training_loss, Stage};
use lanecast_model::{
    FeatureStats, FeatureSums, ForwardMode, Gimtp, GimtpConfig, GroupInput, GroupTruth, LossConfig,
    ModelError,
};
use rand::rngs::StdRng;
use rand::seq::SliceRandom;
use rand::SeedableRng;
use serde::Serialize;

use crate::checkpoint::{
    first_difference, read_state, state_bytes, write_atomic, Best, RunIdentity, TrainState,
};
use crate::convert::{to_input, to_truth};
use crate::eval::evaluate;
use crate::init::InitWeights;
use crate::optim::Adam;
use crate::source::{fetch, SampleSource};

/// File names inside [`TrainOptions::out_dir`].
pub mod files {
    pub const STATE: &str = "state.safetensors";
    pub const LAST: &str = "last.safetensors";
    pub const BEST: &str = "best.safetensors";
    pub const LOG: &str = "train_log.csv";
}

/// Knobs of a training run. The defaults are the shipped weights' schedule; the paper's
/// learning rate, 0.01 decayed by 0.95, settled near constant velocity on the profile corpus
/// (train/README.md).
#[derive(Debug, Clone)]
pub struct TrainOptions {
    pub epochs: usize,
    pub batch_size: usize,
    pub learning_rate: f64,
    /// Multiplies the learning rate after every epoch.
    pub lr_decay: f64,
    /// Largest global gradient norm; larger gradients are scaled down to it.
    pub clip_norm: f64,
    /// Loss weights and the MSE warm-up of eq. 36.
    pub loss: LossConfig,
    pub seed: u64,
    /// Train each epoch on this many training samples (a fresh seeded draw per epoch) instead
    /// of all of them: subsampling for large corpora.
    pub samples_per_epoch: Option<usize>,
    /// Holds [`files`]: the resume state, the last and the best weights, the CSV log.
    pub out_dir: PathBuf,
    /// Continue the run in `out_dir` (an error when there is none).
    pub resume: bool,
    /// Start from this weights file instead of a seeded initialisation (fine-tuning): its
    /// parameters, feature statistics and log-sigma clamps, with a fresh optimiser.
    pub init: Option<PathBuf>,
    /// Goes into the weights' metadata (data, commit, ...).
    pub provenance: BTreeMap<String, String>,
}

impl Default for TrainOptions {
    fn default() -> Self {
        Self {
            epochs: 20,
            batch_size: 64,
            learning_rate: 0.003,
            lr_decay: 0.962,
            clip_norm: 5.0,
            loss: LossConfig::default(),
            seed: 1,
            samples_per_epoch: None,
            out_dir: PathBuf::from("runs/train"),
            resume: false,
            init: None,
            provenance: BTreeMap::new(),
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error(transparent)]
    Model(#[from] ModelError),
    /// A training sample could not be read (a bad cache record: the message names it).
    #[error(transparent)]
    Data(#[from] DataError),
    #[error("tensor operation failed: {0}")]
    Tensor(#[from] candle_core::Error),
    #[error("{path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("cannot train: {0}")]
    Setup(String),
}

/// One row of `train_log.csv`, and what the observer hears after each epoch.
#[derive(Debug, Clone, Serialize)]
pub struct EpochLog {
    pub epoch: usize,
    pub stage: &'static str,
    pub learning_rate: f64,
    pub train_loss: f64,
    pub val_rmse_fused_mean: f64,
    pub val_rmse_fused_last: f64,
    pub val_nll: f64,
    pub val_lateral_accuracy: f64,
    pub seconds: f64,
    /// This epoch became `best.safetensors`.
    pub best: bool,
}

/// What the observer of [`train`] hears; returning `ControlFlow::Break` from any event stops
/// the run at once (the unfinished epoch is dropped, the files keep the last finished one).
#[derive(Debug)]
pub enum TrainEvent<'a> {
    Started { first_epoch: usize, epochs: usize, samples_per_epoch: usize },
    Batch { epoch: usize, done: usize, total: usize, mean_loss: f64 },
    Epoch(&'a EpochLog),
}

/// What a run produced.
#[derive(Debug, Clone)]
pub struct TrainSummary {
    /// The epochs this call trained.
    pub epochs: Vec<EpochLog>,
    /// The best checkpoint over the whole run, restarts included.
    pub best: Option<Best>,
    pub best_path: PathBuf,
    /// Finished epochs of the whole run.
    pub epochs_done: usize,
    /// The epoch that was cut short by the observer, if any.
    pub interrupted: Option<usize>,
    pub seconds: f64,
}

/// Trains `cfg` on `train`, validates on `val` after every epoch and keeps the best checkpoint
/// ([`Best::beats`]) across restarts. `observe` hears every batch and epoch.
///
/// The samples are read a batch at a time (plus one pass over `train` at the start for the
/// run identity and the feature statistics), so `train` and `val` can be splits of a mapped
/// cache larger than memory; a slice in memory gives the same run, bit for bit.
pub fn train(
    cfg: &GimtpConfig,
    train: &(impl SampleSource + ?Sized),
    val: &(impl SampleSource + ?Sized),
    opts: &TrainOptions,
    observe: &mut dyn FnMut(TrainEvent) -> ControlFlow<()>,
) -> Result<TrainSummary, TrainError> {
    if train.is_empty() || val.is_empty() {
        return Err(TrainError::Setup(format!(
            "need training and validation samples, got {} and {}",
            train.len(),
            val.len()
        )));
    }
    std::fs::create_dir_all(&opts.out_dir).map_err(|source| io_err(&opts.out_dir, source))?;
    let init = opts.init.as_deref().map(|p| InitWeights::read(p, cfg)).transpose()?;
    let cfg = init.as_ref().map_or(cfg, |i| &i.config);
    let (fingerprint, stats) = scan(train)?;
    let identity = identity(cfg, train.len(), fingerprint, opts, init.as_ref());
    let varmap = VarMap::new();
    let (model, mut adam, mut state) = start(cfg, stats, opts, &varmap, identity, init.as_ref())?;
    let eval_model = model.detached()?;
    let mut log = CsvLog::open(&opts.out_dir.join(files::LOG), state.epochs_done > 0)?;
    let started = Instant::now();
    let per_epoch = opts.samples_per_epoch.map_or(train.len(), |n| n.min(train.len()));
    let mut summary = TrainSummary {
        epochs: Vec::new(),
        best: state.best,
        best_path: opts.out_dir.join(files::BEST),
        epochs_done: state.epochs_done,
        interrupted: None,
        seconds: 0.0,
    };
    if observe(TrainEvent::Started {
        first_epoch: state.epochs_done,
        epochs: opts.epochs,
        samples_per_epoch: per_epoch,
    })
    .is_break()
    {
        summary.interrupted = Some(state.epochs_done);
        return Ok(summary);
    }
    for epoch in state.epochs_done..opts.epochs {
        let t0 = Instant::now();
        let Some(train_loss) = run_epoch(&model, train, &mut adam, epoch, per_epoch, opts, observe)? else {
            summary.interrupted = Some(epoch);
            break;
        };
        // What is validated and saved is the served classifier: the class weights of the
        // lateral loss taken back out (a no-op with unit weights).
        let served = eval_model.with_lateral_logit_offset(opts.loss.lateral_logit_offset())?;
        let report = evaluate(&served, val, opts.batch_size)?;
        let mean_rmse = report.rmse_fused.iter().sum::<f64>() / report.rmse_fused.len().max(1) as f64;
        let stage = opts.loss.stage(epoch);
        let candidate = Best { epoch, nll_stage: stage == Stage::Nll, val_rmse_fused_mean: mean_rmse };
        let is_best = mean_rmse.is_finite() && candidate.beats(state.best.as_ref());
        let row = EpochLog {
            epoch,
            stage: stage.name(),
            learning_rate: adam.learning_rate(),
            train_loss,
            val_rmse_fused_mean: mean_rmse,
            val_rmse_fused_last: report.rmse_fused.last().copied().unwrap_or(f64::NAN),
            val_nll: report.nll,
            val_lateral_accuracy: report.lateral_accuracy,
            seconds: t0.elapsed().as_secs_f64(),
            best: is_best,
        };
        let provenance = provenance(opts, epoch, init.as_ref());
        if is_best {
            state.best = Some(candidate);
            write_atomic(&opts.out_dir.join(files::BEST), &served.to_safetensors_bytes(&provenance)?)?;
        }
        write_atomic(&opts.out_dir.join(files::LAST), &served.to_safetensors_bytes(&provenance)?)?;
        adam.set_learning_rate(adam.learning_rate() * opts.lr_decay);
        state.epochs_done = epoch + 1;
        state.optimiser_steps = adam.step_count();
        state.learning_rate = adam.learning_rate();
        let bytes = state_bytes(
            &state,
            model.named_parameters(),
            &adam.moments(),
            model.feature_stats(),
            &provenance,
        )?;
        write_atomic(&opts.out_dir.join(files::STATE), &bytes)?;
        log.write(&row)?;
        summary.best = state.best;
        summary.epochs_done = state.epochs_done;
        let stop = observe(TrainEvent::Epoch(&row)).is_break();
        summary.epochs.push(row);
        if stop && epoch + 1 < opts.epochs {
            summary.interrupted = Some(epoch + 1);
            break;
        }
    }
    summary.seconds = started.elapsed().as_secs_f64();
    Ok(summary)
}

/// One pass over the training samples, in order: the fingerprint of their keys (recording,
/// target, frame) for the run identity, and the statistics of their inputs for a fresh model
/// (a resumed one brings its own; they cost little next to decoding, which the keys need).
fn scan(train: &(impl SampleSource + ?Sized)) -> Result<(String, FeatureStats), DataError> {
    let mut keys = Vec::with_capacity(train.len() * 16);
    let mut sums = FeatureSums::default();
    for i in 0..train.len() {
        let s = train.sample(i)?;
        keys.extend(s.recording.to_le_bytes());
        keys.extend(s.target.to_le_bytes());
        keys.extend(s.frame.to_le_bytes());
        sums.add(&to_input(&s));
    }
    Ok((format!("{:016x}", fnv1a64(&keys)), sums.stats()))
}

/// The run's identity: the config, the options that shape the trajectory, and the data.
fn identity(
    cfg: &GimtpConfig,
    count: usize,
    fingerprint: String,
    opts: &TrainOptions,
    init: Option<&InitWeights>,
) -> RunIdentity {
    RunIdentity {
        config: cfg.clone(),
        loss: opts.loss.clone(),
        batch_size: opts.batch_size,
        learning_rate: opts.learning_rate,
        lr_decay: opts.lr_decay,
        clip_norm: opts.clip_norm,
        seed: opts.seed,
        samples_per_epoch: opts.samples_per_epoch,
        data_count: count,
        data_fingerprint: fingerprint,
        init: init.map(|i| i.fingerprint.clone()),
    }
}

/// A fresh seeded model with `stats` of the training inputs, the `--init` weights with their
/// own statistics (the network was trained on them), or the resume point.
fn start(
    cfg: &GimtpConfig,
    stats: FeatureStats,
    opts: &TrainOptions,
    varmap: &VarMap,
    identity: RunIdentity,
    init: Option<&InitWeights>,
) -> Result<(Gimtp, Adam, TrainState), TrainError> {
    let path = opts.out_dir.join(files::STATE);
    if !opts.resume {
        if path.exists() {
            return Err(TrainError::Setup(format!(
                "{} holds a training run already: continue it with --resume, or choose another output directory",
                opts.out_dir.display()
            )));
        }
        let model = match init {
            Some(init) => init.trainable(varmap)?,
            None => Gimtp::init_trainable(cfg, opts.seed, varmap)?.with_feature_stats(stats)?,
        };
        let adam = Adam::new(varmap, opts.learning_rate)?;
        let state = TrainState {
            epochs_done: 0,
            optimiser_steps: 0,
            learning_rate: opts.learning_rate,
            best: None,
            run: identity,
        };
        return Ok((model, adam, state));
    }
    if !path.exists() {
        return Err(TrainError::Setup(format!(
            "--resume: there is nothing to resume in {} (no {})",
            opts.out_dir.display(),
            files::STATE
        )));
    }
    let loaded = read_state(&path)?;
    if let Some(d) = first_difference(&loaded.state.run, &identity) {
        return Err(TrainError::Setup(format!("cannot resume {}: {d}", path.display())));
    }
    let model = Gimtp::from_tensors(cfg, loaded.params, Some(varmap))?
        .with_feature_stats(loaded.stats)?
        .with_provenance(loaded.provenance);
    let mut adam = Adam::new(varmap, opts.learning_rate)?;
    adam.restore(&loaded.moments, loaded.state.optimiser_steps, loaded.state.learning_rate)
        .map_err(|m| TrainError::Setup(format!("{}: {m}", path.display())))?;
    Ok((model, adam, loaded.state))
}

/// One epoch; `None` when the observer stopped it.
fn run_epoch(
    model: &Gimtp,
    train: &(impl SampleSource + ?Sized),
    adam: &mut Adam,
    epoch: usize,
    per_epoch: usize,
    opts: &TrainOptions,
    observe: &mut dyn FnMut(TrainEvent) -> ControlFlow<()>,
) -> Result<Option<f64>, TrainError> {
    let mut order: Vec<usize> = (0..train.len()).collect();
    order.shuffle(&mut StdRng::seed_from_u64(opts.seed ^ (epoch as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)));
    order.truncate(per_epoch);
    let (mut sum, mut count) = (0.0, 0usize);
    for chunk in order.chunks(opts.batch_size.max(1)) {
        let samples = fetch(train, chunk.iter().copied())?;
        let inputs: Vec<GroupInput> = samples.iter().map(|s| to_input(s)).collect();
        let truths: Vec<GroupTruth> = samples.iter().map(|s| to_truth(s)).collect();
        let batch = model.batch(&inputs, Some(&truths))?;
        let out = model.forward(&batch, ForwardMode::Train)?;
        let parts = loss_parts_weighted(&out, &batch, &opts.loss.lateral_weights)?;
        let loss = training_loss(&opts.loss, &parts, model.named_parameters(), epoch)?;
        let value = f64::from(loss.to_scalar::<f32>()?);
        if !value.is_finite() {
            return Err(TrainError::Setup(format!(
                "loss became {value} in epoch {epoch}: lower the learning rate"
            )));
        }
        let mut grads = loss.backward()?;
        clip_gradients(&mut grads, adam, opts.clip_norm)?;
        adam.step(&grads)?;
        sum += value * chunk.len() as f64;
        count += chunk.len();
        let event =
            TrainEvent::Batch { epoch, done: count, total: order.len(), mean_loss: sum / count as f64 };
        if observe(event).is_break() {
            return Ok(None);
        }
    }
    Ok(Some(sum / count.max(1) as f64))
}

/// Scales all gradients by `max_norm / norm` when their global L2 norm exceeds `max_norm`.
/// The squared norms are summed as tensors so the step reads back one scalar, not one per variable.
fn clip_gradients(grads: &mut GradStore, adam: &Adam, max_norm: f64) -> Result<(), TrainError> {
    let squares = adam
        .vars()
        .filter_map(|v| grads.get(v.as_tensor()))
        .map(|g| g.sqr()?.sum_all())
        .collect::<Result<Vec<_>, _>>()?;
    if squares.is_empty() {
        return Ok(());
    }
    let norm = f64::from(candle_core::Tensor::stack(&squares, 0)?.sum_all()?.to_scalar::<f32>()?).sqrt();
    if norm > max_norm {
        let scale = max_norm / norm;
        for var in adam.vars() {
            if let Some(g) = grads.remove(var.as_tensor()) {
                grads.insert(var.as_tensor(), (g * scale)?);
            }
        }
    }
    Ok(())
}

fn provenance(opts: &TrainOptions, epoch: usize, init: Option<&InitWeights>) -> BTreeMap<String, String> {
    let mut p = opts.provenance.clone();
    if let Some(init) = init {
        p.insert("init".into(), init.describe());
    }
    p.insert("epoch".into(), epoch.to_string());
    p.insert("seed".into(), opts.seed.to_string());
    p.insert("epochs_planned".into(), opts.epochs.to_string());
    p.insert("learning_rate".into(), opts.learning_rate.to_string());
    p.insert("lr_decay".into(), opts.lr_decay.to_string());
    p.insert("batch_size".into(), opts.batch_size.to_string());
    p.insert("loss".into(), serde_json::to_string(&opts.loss).unwrap_or_default());
    p
}

fn io_err(path: &Path, source: std::io::Error) -> TrainError {
    TrainError::Io { path: path.display().to_string(), source }
}

struct CsvLog {
    writer: csv::Writer<std::fs::File>,
    path: PathBuf,
}

impl CsvLog {
    fn open(path: &Path, append: bool) -> Result<Self, TrainError> {
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(append)
            .write(true)
            .truncate(!append)
            .open(path)
            .map_err(|source| io_err(path, source))?;
        let writer = csv::WriterBuilder::new().has_headers(!append).from_writer(file);
        Ok(Self { writer, path: path.to_path_buf() })
    }

    fn write(&mut self, row: &EpochLog) -> Result<(), TrainError> {
        let err = |e: csv::Error| io_err(&self.path, std::io::Error::other(e));
        self.writer.serialize(row).map_err(err)?;
        self.writer.flush().map_err(|source| io_err(&self.path, source))
    }
}
