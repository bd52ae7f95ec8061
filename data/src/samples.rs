//! Vehicle-group samples by the CS-LSTM protocol: `history` steps of history ending at the
//! current step T (3 s + current = 16 at 5 Hz) and `future` steps after it (5 s = 25).
//!
//! A target needs every step of its history and future. The 8 neighbour slots are filled at
//! step T by [`lanecast_vocab::neighbours::assign_slots`] from all tracks of the recording (whatever their
//! split), and each slot's vehicle is then followed through history and future, masked
//! (`present = 0`, all features 0) where it has no data. Positions are in the target-at-T
//! frame: origin at the target's centre at T, x the driving direction, y positive left.

use std::collections::HashMap;

use crate::labels::{
    lane_change_events, lateral_labels, longitudinal_labels, LabelConfig, Lateral, Longitudinal,
};
use crate::split::{split_ids, Split};
use crate::track::{Recording, Track};
use lanecast_vocab::neighbours::{assign_slots, Candidate};
use lanecast_vocab::{slot, N_NODES};

/// Features per node and step, indexed by [`feature`].
pub const FEATURES: usize = 8;

/// Feature indices of a node state.
pub mod feature {
    pub const X: usize = 0;
    pub const Y: usize = 1;
    pub const VX: usize = 2;
    pub const VY: usize = 3;
    pub const LENGTH: usize = 4;
    pub const WIDTH: usize = 5;
    /// Vehicle class index (0 car, 1 truck, 2 motorcycle) as a float.
    pub const CLASS: usize = 6;
    /// 1 where the node has data at this step, else 0 (and all other features 0).
    pub const PRESENT: usize = 7;
}

/// States of all nodes at one step, in node order.
pub type NodeStates = [[f32; FEATURES]; N_NODES];

/// Sample geometry and labelling; T, F and dt live here, not in constants.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleConfig {
    /// History steps including the current one (T).
    pub history: usize,
    /// Future steps (F).
    pub future: usize,
    /// Model step, s.
    pub dt: f32,
    /// A target contributes a sample every `stride` model steps (on absolute steps).
    pub stride: usize,
    /// Neighbours farther than this (centre distance along the road) are not slotted, m.
    pub neighbour_range: f32,
    pub labels: LabelConfig,
}

impl Default for SampleConfig {
    fn default() -> Self {
        Self {
            history: 16,
            future: 25,
            dt: 0.2,
            stride: 5,
            neighbour_range: lanecast_vocab::neighbours::NEIGHBOUR_RANGE_M,
            labels: LabelConfig::default(),
        }
    }
}

/// One vehicle group with its future and per-step intention labels.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    pub recording: u32,
    pub target: u32,
    /// Source frame number (25 Hz for highD, 10 Hz for NGSIM) of the current step T.
    pub frame: i64,
    pub split: Split,
    /// Vehicle id per node (index 0 the target), 0 where the slot is empty.
    pub ids: [u32; N_NODES],
    /// `history[k]`, oldest first; the last is step T.
    pub history: Vec<NodeStates>,
    /// `future[k]` is step T + 1 + k.
    pub future: Vec<NodeStates>,
    /// Lateral intention per future step.
    pub lateral: Vec<Lateral>,
    /// Longitudinal intention per future step.
    pub longitudinal: Vec<Longitudinal>,
}

/// Counts of samples per split and of future steps per intention class.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Balance {
    pub split: [u64; 3],
    pub lateral: [u64; 3],
    pub longitudinal: [u64; 3],
}

impl Balance {
    pub fn add(&mut self, s: &Sample) {
        self.split[s.split as usize] += 1;
        s.lateral.iter().for_each(|l| self.lateral[*l as usize] += 1);
        s.longitudinal.iter().for_each(|l| self.longitudinal[*l as usize] += 1);
    }

    pub fn samples(&self) -> u64 {
        self.split.iter().sum()
    }

    pub fn merge(&mut self, other: &Balance) {
        for (a, b) in [(&mut self.split, &other.split), (&mut self.lateral, &other.lateral)] {
            a.iter_mut().zip(b).for_each(|(a, b)| *a += b);
        }
        self.longitudinal.iter_mut().zip(&other.longitudinal).for_each(|(a, b)| *a += b);
    }
}

/// All samples of a recording, ordered by target id then step.
pub fn extract_samples(recording: &Recording, cfg: &SampleConfig) -> Vec<Sample> {
    let mut out = Vec::new();
    for_each_sample(recording, cfg, |s| {
        out.push(s);
        Ok::<(), std::convert::Infallible>(())
    })
    .unwrap_or_else(|never| match never {});
    out
}

/// Streams the samples of a recording (same order as [`extract_samples`]) into `visit`,
/// so a large recording never holds all its samples; stops at the first error of `visit`.
pub fn for_each_sample<E>(
    recording: &Recording,
    cfg: &SampleConfig,
    mut visit: impl FnMut(Sample) -> Result<(), E>,
) -> Result<(), E> {
    let index = StepIndex::new(&recording.tracks);
    let ids: Vec<u32> = recording.tracks.iter().map(|t| t.id).collect();
    let splits = split_ids(recording.id, &ids);
    for (ti, target) in recording.tracks.iter().enumerate() {
        let events = lane_change_events(target);
        let split = splits.get(&target.id).copied().unwrap_or(Split::Train);
        for t in sample_steps(target, cfg) {
            let slots = slots_at(&recording.tracks, &index, ti, t, cfg.neighbour_range);
            let first_future = t + 1;
            let mut sample = Sample {
                recording: recording.id,
                target: target.id,
                frame: t * recording.frames_per_step,
                split,
                ids: slots.map(|s| s.map_or(0, |j| recording.tracks[j].id)),
                history: Vec::with_capacity(cfg.history),
                future: Vec::with_capacity(cfg.future),
                lateral: lateral_labels(&events, first_future, cfg.future, cfg.dt, &cfg.labels),
                longitudinal: longitudinal_labels(target, first_future, cfg.future, cfg.dt, &cfg.labels),
            };
            let origin = target.at(t).map_or((0.0, 0.0), |p| (p.x, p.y));
            let first = t + 1 - cfg.history as i64;
            for step in first..=t + cfg.future as i64 {
                let states = node_states(&recording.tracks, &slots, step, origin);
                if step <= t {
                    sample.history.push(states);
                } else {
                    sample.future.push(states);
                }
            }
            visit(sample)?;
        }
    }
    Ok(())
}

/// The current steps T of the samples of `track`: on the stride, with its full history and
/// future confirmed. A replay that wants exactly the samples' groups (`lanecast demo
/// --every-sample`) asks this.
pub fn sample_steps(track: &Track, cfg: &SampleConfig) -> Vec<i64> {
    let (h, f) = (cfg.history as i64, cfg.future as i64);
    let stride = i64::try_from(cfg.stride.max(1)).unwrap_or(i64::MAX);
    let mut valid_run = 0i64;
    let mut complete = Vec::new();
    // complete[k]: the window of h + f steps ending at step start + k is fully present.
    for p in &track.points {
        valid_run = if p.is_some_and(|p| p.confirmed) { valid_run + 1 } else { 0 };
        complete.push(valid_run >= h + f);
    }
    complete
        .iter()
        .enumerate()
        .filter(|(_, ok)| **ok)
        .map(|(k, _)| track.start + k as i64 - f)
        .filter(|t| t.rem_euclid(stride) == 0)
        .collect()
}

/// Track indices present at each step. Keyed by step, not dense over the recording: frame
/// numbers come from the file, and two tracks far apart must not cost memory for the steps
/// between them.
struct StepIndex {
    present: HashMap<i64, Vec<usize>>,
}

impl StepIndex {
    fn new(tracks: &[Track]) -> Self {
        let mut present: HashMap<i64, Vec<usize>> = HashMap::new();
        for (i, t) in tracks.iter().enumerate() {
            for (k, p) in t.points.iter().enumerate() {
                if p.is_some_and(|p| p.confirmed) {
                    present.entry(t.start + k as i64).or_default().push(i);
                }
            }
        }
        Self { present }
    }

    fn at(&self, step: i64) -> &[usize] {
        self.present.get(&step).map_or(&[], Vec::as_slice)
    }
}

fn slots_at(
    tracks: &[Track],
    index: &StepIndex,
    target: usize,
    step: i64,
    range: f32,
) -> [Option<usize>; N_NODES] {
    let me = &tracks[target];
    let Some(p) = me.at(step) else {
        return [None; N_NODES];
    };
    let candidates: Vec<Candidate<usize>> = index
        .at(step)
        .iter()
        .filter_map(|&j| {
            let other = &tracks[j];
            let q = other.at(step)?;
            (j != target && other.road == me.road).then_some(Candidate {
                key: j,
                lane_offset: q.lane - p.lane,
                dx: q.x - p.x,
                length: other.length,
            })
        })
        .collect();
    let mut slots = assign_slots(me.length, &candidates, range);
    slots[slot::TARGET] = Some(target);
    slots
}

fn node_states(
    tracks: &[Track],
    slots: &[Option<usize>; N_NODES],
    step: i64,
    origin: (f32, f32),
) -> NodeStates {
    let mut states = [[0.0; FEATURES]; N_NODES];
    for (node, slot) in slots.iter().enumerate() {
        let Some(track) = slot.map(|j| &tracks[j]) else {
            continue;
        };
        let Some(p) = track.at(step) else { continue };
        states[node] = [
            p.x - origin.0,
            p.y - origin.1,
            p.vx,
            p.vy,
            track.length,
            track.width,
            track.class.index() as f32,
            1.0,
        ];
    }
    states
}
