//! Scoring the demo's predictions once what they predicted has happened, and its latencies.

use std::collections::VecDeque;

use lanecast_data::Recording;
use lanecast_schema::{Prediction, VehicleGroup, VehicleState};

use super::stream;

/// Horizons reported, in seconds.
pub const HORIZONS_S: [usize; 5] = [1, 2, 3, 4, 5];

/// One answered group, kept until its horizon has passed.
#[derive(Debug, Clone)]
pub struct Issued {
    /// Model step of the group's last history step.
    pub step: i64,
    pub group: Box<VehicleGroup>,
    pub prediction: Box<Prediction>,
}

impl Issued {
    /// The target at the last history step.
    fn now(&self) -> &VehicleState {
        let last = (self.group.n_steps as usize).saturating_sub(1);
        &self.group.states[last][0]
    }

    /// Where the target was at the last history step: the origin of the prediction's frame.
    pub fn origin(&self) -> [f32; 2] {
        self.now().position
    }

    /// The target's actual positions 1..=F steps later in the prediction's frame, as far as
    /// the recording has them.
    pub fn truth(&self, rec: &Recording) -> Vec<[f32; 2]> {
        let [ox, oy] = self.origin();
        let Some(track) = stream::track(rec, self.group.target_id) else { return Vec::new() };
        (1..=self.prediction.steps() as i64)
            .map_while(|k| track.at(self.step + k).map(|p| [p.x - ox, p.y - oy]))
            .collect()
    }

    /// The strongest lane-change belief over the horizon: probability and direction.
    pub fn lane_change(&self) -> (f32, &'static str) {
        let steps = &self.prediction.lateral[..self.prediction.steps()];
        let left = steps.iter().map(|p| p[1]).fold(0.0, f32::max);
        let right = steps.iter().map(|p| p[2]).fold(0.0, f32::max);
        if left >= right {
            (left, "left")
        } else {
            (right, "right")
        }
    }
}

/// Root-mean-square displacement error per reported horizon.
#[derive(Debug, Clone, Default)]
pub struct Rmse {
    sum_sq: [f64; HORIZONS_S.len()],
    count: [u64; HORIZONS_S.len()],
}

impl Rmse {
    fn add(&mut self, h: usize, predicted: [f32; 2], actual: [f32; 2]) {
        let (dx, dy) = ((predicted[0] - actual[0]) as f64, (predicted[1] - actual[1]) as f64);
        self.sum_sq[h] += dx * dx + dy * dy;
        self.count[h] += 1;
    }

    /// RMSE in metres at `HORIZONS_S[h]`, NaN before the first scored prediction.
    pub fn at(&self, h: usize) -> f64 {
        (self.sum_sq[h] / self.count[h] as f64).sqrt()
    }

    pub fn count(&self, h: usize) -> u64 {
        self.count[h]
    }
}

/// Predictions waiting for their future, and the errors of those whose future has come.
#[derive(Debug)]
pub struct Scorer {
    pending: VecDeque<Issued>,
    steps_per_s: usize,
    pub fused: Rmse,
    pub best_mode: Rmse,
    pub constant_velocity: Rmse,
    /// The scored prediction with the strongest lane-change belief, with its truth.
    pub showcase: Option<(Issued, Vec<[f32; 2]>)>,
}

impl Scorer {
    pub fn new(dt: f32) -> Self {
        Self {
            pending: VecDeque::new(),
            steps_per_s: (1.0 / dt).round().max(1.0) as usize,
            fused: Rmse::default(),
            best_mode: Rmse::default(),
            constant_velocity: Rmse::default(),
            showcase: None,
        }
    }

    pub fn issue(&mut self, issued: Issued) {
        self.pending.push_back(issued);
    }

    /// Scores every prediction whose horizon ends at or before `now`.
    pub fn resolve(&mut self, rec: &Recording, now: i64) {
        while self.pending.front().is_some_and(|p| p.step + p.prediction.steps() as i64 <= now) {
            if let Some(issued) = self.pending.pop_front() {
                self.score(rec, issued);
            }
        }
    }

    fn score(&mut self, rec: &Recording, issued: Issued) {
        let truth = issued.truth(rec);
        let p = &issued.prediction;
        let v = issued.now().velocity;
        let best = p.most_probable_mode();
        for (h, &s) in HORIZONS_S.iter().enumerate() {
            let k = s * self.steps_per_s;
            let Some(&actual) = truth.get(k - 1) else { continue };
            let t = k as f32 / self.steps_per_s as f32;
            self.fused.add(h, p.fused[k - 1].mu, actual);
            self.best_mode.add(h, best.trajectory[k - 1].mu, actual);
            self.constant_velocity.add(h, [v[0] * t, v[1] * t], actual);
        }
        if truth.len() != p.steps() {
            return;
        }
        let interest = showcase_interest(&issued, &truth);
        if self.showcase.as_ref().is_none_or(|(s, t)| interest > showcase_interest(s, t)) {
            self.showcase = Some((issued, truth));
        }
    }
}

/// How well a scored prediction shows what the model does: a lane change that was still to
/// come, weighted by the probability given to its direction, beats any lane-change belief.
fn showcase_interest(issued: &Issued, truth: &[[f32; 2]]) -> f32 {
    const LANE_CHANGE_M: f32 = 2.5;
    let lateral = truth.last().map_or(0.0, |p| p[1]);
    let steps = &issued.prediction.lateral[..issued.prediction.steps()];
    let towards = |i: usize| steps.iter().map(|p| p[i]).fold(0.0, f32::max);
    match lateral {
        y if y > LANE_CHANGE_M => 1.0 + towards(1),
        y if y < -LANE_CHANGE_M => 1.0 + towards(2),
        _ => issued.lane_change().0,
    }
}

/// Latency samples in nanoseconds.
#[derive(Debug, Clone, Default)]
pub struct Latencies {
    samples: Vec<u64>,
}

impl Latencies {
    pub fn push(&mut self, ns: u64) {
        self.samples.push(ns);
    }

    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// The `q` quantiles in milliseconds (nearest rank), NaN when empty.
    pub fn quantiles_ms<const N: usize>(&self, q: [f64; N]) -> [f64; N] {
        let mut sorted = self.samples.clone();
        sorted.sort_unstable();
        q.map(|q| match sorted.len() {
            0 => f64::NAN,
            n => sorted[((n - 1) as f64 * q).round() as usize] as f64 / 1e6,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rmse_is_root_mean_square_of_displacements() {
        let mut r = Rmse::default();
        r.add(0, [3.0, 4.0], [0.0, 0.0]);
        r.add(0, [0.0, 0.0], [0.0, 0.0]);
        assert!((r.at(0) - (25.0f64 / 2.0).sqrt()).abs() < 1e-12);
        assert_eq!(r.count(0), 2);
        assert!(r.at(1).is_nan());
    }

    #[test]
    fn quantiles_use_nearest_rank() {
        let mut l = Latencies::default();
        (1..=100u64).for_each(|ms| l.push(ms * 1_000_000));
        assert_eq!(l.quantiles_ms([0.0, 0.5, 0.99, 1.0]), [1.0, 51.0, 99.0, 100.0]);
        assert!(Latencies::default().quantiles_ms([0.5])[0].is_nan());
    }
}
