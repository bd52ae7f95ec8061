//! `lanecast eval`: a network and the constant-velocity baseline on the same samples.

use std::collections::HashMap;
use std::sync::mpsc::{sync_channel, Receiver};
use std::sync::Mutex;

use lanecast_data::labels::lane_change_events;
use lanecast_data::samples::feature;
use lanecast_data::{for_each_sample, Recording, Sample, SampleConfig, Split};
use lanecast_model::{ModelError, Predictor};

use crate::convert::{to_input, to_truth};
use crate::metrics::{Crossing, EvalReport, Evaluator};
use crate::source::{fetch, SampleSource};

/// Predicts every sample in batches of `batch_size` and scores it (no lane-change anticipation:
/// bare samples do not say where their target crosses a lane).
///
/// The samples stream from `samples` a batch at a time: training validates a split of a mapped
/// cache this way after every epoch, and holding the decoded split instead would keep a tenth
/// of the corpus in memory for the whole run to save one decode per sample and epoch, which
/// is small next to the forward pass. A bad record is [`ModelError::Input`] naming it.
pub fn evaluate<P: Predictor + ?Sized, S: SampleSource + ?Sized>(
    model: &P,
    samples: &S,
    batch_size: usize,
) -> Result<EvalReport, ModelError> {
    let cfg = model.config();
    let mut evaluator = Evaluator::new(cfg.f_fut, cfg.dt);
    let batch = batch_size.max(1);
    for start in (0..samples.len()).step_by(batch) {
        let chunk = fetch(samples, start..(start + batch).min(samples.len()))
            .map_err(|e| ModelError::Input(e.to_string()))?;
        score(model, chunk.iter().map(|s| (s.as_ref(), None)), &mut evaluator)?;
    }
    Ok(evaluator.report(false))
}

/// How [`evaluate_recordings`] runs.
#[derive(Debug, Clone)]
pub struct EvalOptions {
    pub batch_size: usize,
    /// Worker threads, each predicting whole batches (call `lanecast_model::force_single_thread`
    /// first when more than one: candle's own threads would compete with them).
    pub threads: usize,
    /// Only samples of this split (None: all).
    pub split: Option<Split>,
}

impl Default for EvalOptions {
    fn default() -> Self {
        Self { batch_size: 64, threads: 1, split: None }
    }
}

type Job = Vec<(Sample, Option<Crossing>)>;

/// Streams the samples of `recordings` (never all in memory) through `model` on
/// `opts.threads` workers, with lane-change anticipation from the recordings' lane crossings.
pub fn evaluate_recordings<P: Predictor + Sync + ?Sized>(
    model: &P,
    recordings: &[Recording],
    sample_cfg: &SampleConfig,
    opts: &EvalOptions,
) -> Result<EvalReport, ModelError> {
    let (f, dt) = (model.config().f_fut, model.config().dt);
    let threads = opts.threads.max(1);
    let (send, receive) = sync_channel::<Job>(2 * threads);
    let receive = Mutex::new(receive);
    let mut total = Evaluator::new(f, dt);
    std::thread::scope(|scope| -> Result<(), ModelError> {
        let workers: Vec<_> = (0..threads).map(|_| scope.spawn(|| worker(model, &receive, f, dt))).collect();
        let mut job: Job = Vec::with_capacity(opts.batch_size);
        for rec in recordings {
            let crossings = CrossingIndex::new(rec, f);
            // Workers only stop when the queue closes, so a send cannot fail here.
            let _ = for_each_sample(rec, sample_cfg, |s| {
                if opts.split.is_some_and(|k| s.split != k) {
                    return Ok(());
                }
                let c = crossings.of(&s);
                job.push((s, c));
                if job.len() >= opts.batch_size.max(1) {
                    send.send(std::mem::take(&mut job))?;
                }
                Ok::<(), std::sync::mpsc::SendError<Job>>(())
            });
        }
        if !job.is_empty() {
            let _ = send.send(job);
        }
        drop(send);
        for w in workers {
            let part = w.join().map_err(|_| ModelError::Input("an evaluation worker panicked".into()))??;
            total.merge(part);
        }
        Ok(())
    })?;
    Ok(total.report(true))
}

fn worker<P: Predictor + Sync + ?Sized>(
    model: &P,
    jobs: &Mutex<Receiver<Job>>,
    f: usize,
    dt: f32,
) -> Result<Evaluator, ModelError> {
    let mut evaluator = Evaluator::new(f, dt);
    let mut failed = None;
    // After an error the worker still drains the queue, so the producer never blocks on it.
    loop {
        let job = match jobs.lock() {
            Ok(rx) => rx.recv(),
            Err(_) => return Err(ModelError::Input("evaluation queue poisoned".into())),
        };
        let Ok(job) = job else { break };
        if failed.is_none() {
            failed = score(model, job.iter().map(|(s, c)| (s, *c)), &mut evaluator).err();
        }
    }
    failed.map_or(Ok(evaluator), Err)
}

fn score<'a, P: Predictor + ?Sized>(
    model: &P,
    batch: impl Iterator<Item = (&'a Sample, Option<Crossing>)> + Clone,
    evaluator: &mut Evaluator,
) -> Result<(), ModelError> {
    let inputs: Vec<_> = batch.clone().map(|(s, _)| to_input(s)).collect();
    for ((sample, crossing), pred) in batch.zip(model.predict(&inputs)?) {
        evaluator.add(&pred, &to_truth(sample), target_velocity(sample), crossing);
    }
    Ok(())
}

/// The lane crossings of every track of a recording, to find the one inside a sample's future.
struct CrossingIndex {
    recording: u32,
    frames_per_step: i64,
    future: i64,
    events: HashMap<u32, Vec<(i64, u8)>>,
}

impl CrossingIndex {
    fn new(rec: &Recording, future: usize) -> Self {
        let events = rec
            .tracks
            .iter()
            .map(|t| (t.id, lane_change_events(t).into_iter().map(|(e, d)| (e, d as u8)).collect()))
            .collect();
        Self { recording: rec.id, frames_per_step: rec.frames_per_step.max(1), future: future as i64, events }
    }

    /// The first crossing of the sample's target in steps T+1..=T+F.
    fn of(&self, s: &Sample) -> Option<Crossing> {
        let now = s.frame / self.frames_per_step;
        let &(step, direction) =
            self.events.get(&s.target)?.iter().find(|(e, _)| *e > now && *e <= now + self.future)?;
        Some(Crossing {
            event: (self.recording, s.target, step),
            future_index: (step - now - 1) as usize,
            direction,
        })
    }
}

/// The target's velocity at the current step, the constant-velocity baseline's only input.
pub fn target_velocity(sample: &Sample) -> [f32; 2] {
    sample.history.last().map_or([0.0; 2], |s| [s[0][feature::VX], s[0][feature::VY]])
}
