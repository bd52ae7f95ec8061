//! The evaluation protocol of the field and what the suite adds to it:
//! RMSE per future step for the most probable mode and the fused trajectory beside a
//! constant-velocity baseline on the same samples; NLL and ellipse coverage of the fused
//! Gaussians; intention accuracy, per-class precision and recall and a calibration error;
//! lane-change anticipation; and how smooth the predictions are along the horizon.

use std::collections::HashMap;

use lanecast_model::{Gaussian2, GroupPrediction, GroupTruth};
use serde::Serialize;

/// Probability that a 2-D Gaussian sample falls inside its 1-sigma ellipse, 1 - e^(-1/2).
pub const NOMINAL_COVERAGE_1SIGMA: f64 = 0.393_469_340_287_366_6;
/// Probability that a 2-D Gaussian sample falls inside its 2-sigma ellipse, 1 - e^(-2).
pub const NOMINAL_COVERAGE_2SIGMA: f64 = 0.864_664_716_763_387_3;
/// A trajectory jumps where the second difference of its lateral position exceeds this (m):
/// 0.25 m in 0.2 s steps is 6.25 m/s^2 of lateral acceleration, more than a lane change takes.
pub const LATERAL_JUMP_M: f32 = 0.25;
/// Confidence bins of the expected calibration error.
const ECE_BINS: usize = 10;
const CLASSES: usize = 3;

/// A lane crossing of the target inside a sample's future, for the anticipation metric.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Crossing {
    /// (recording, target, model step of the crossing): the same event seen from several samples.
    pub event: (u32, u32, i64),
    /// Index of the crossing step in the sample's future (0 = T + 1).
    pub future_index: usize,
    /// Lateral class of the change (1 left, 2 right).
    pub direction: u8,
}

/// Confusion matrix and calibration bins of one intention axis.
#[derive(Debug, Clone, Default)]
struct ClassCounts {
    /// `confusion[truth][predicted]`.
    confusion: [[u64; CLASSES]; CLASSES],
    /// Per confidence bin: steps, sum of confidences, correct steps.
    bins: [(u64, f64, u64); ECE_BINS],
}

impl ClassCounts {
    fn add(&mut self, p: &[f32; CLASSES], truth: usize) {
        let predicted = argmax(p);
        self.confusion[truth.min(CLASSES - 1)][predicted] += 1;
        let confidence = f64::from(p[predicted]);
        let bin = ((confidence * ECE_BINS as f64) as usize).min(ECE_BINS - 1);
        let b = &mut self.bins[bin];
        b.0 += 1;
        b.1 += confidence;
        b.2 += u64::from(predicted == truth);
    }

    fn merge(&mut self, other: &Self) {
        for (a, b) in self.confusion.iter_mut().flatten().zip(other.confusion.iter().flatten()) {
            *a += b;
        }
        for (a, b) in self.bins.iter_mut().zip(&other.bins) {
            *a = (a.0 + b.0, a.1 + b.1, a.2 + b.2);
        }
    }

    fn total(&self) -> u64 {
        self.confusion.iter().flatten().sum()
    }

    fn report(&self) -> ClassReport {
        let total = self.total().max(1) as f64;
        let support: Vec<u64> = self.confusion.iter().map(|row| row.iter().sum()).collect();
        let predicted: Vec<u64> =
            (0..CLASSES).map(|c| self.confusion.iter().map(|row| row[c]).sum()).collect();
        let ratio = |n: u64, d: u64| (d > 0).then(|| n as f64 / d as f64);
        let ece = self
            .bins
            .iter()
            .filter(|b| b.0 > 0)
            .map(|&(n, conf, correct)| {
                (n as f64 / total) * (conf / n as f64 - correct as f64 / n as f64).abs()
            })
            .sum();
        ClassReport {
            precision: (0..CLASSES).map(|c| ratio(self.confusion[c][c], predicted[c])).collect(),
            recall: (0..CLASSES).map(|c| ratio(self.confusion[c][c], support[c])).collect(),
            support,
            ece,
        }
    }

    fn accuracy(&self) -> f64 {
        (0..CLASSES).map(|c| self.confusion[c][c]).sum::<u64>() as f64 / self.total().max(1) as f64
    }

    /// Accuracy of always predicting class 0 (keep lane, constant speed: the majority).
    fn class0_share(&self) -> f64 {
        self.confusion[0].iter().sum::<u64>() as f64 / self.total().max(1) as f64
    }
}

/// Running sums over evaluated samples; [`Evaluator::merge`] joins the parts of parallel workers.
#[derive(Debug, Clone)]
pub struct Evaluator {
    dt: f32,
    sq_best: Vec<f64>,
    /// Squared errors per axis (x along the road, y across it) at each step, fused and constant
    /// velocity; their sums are the totals.
    sq_fused_axes: Vec<[f64; 2]>,
    sq_cv_axes: Vec<[f64; 2]>,
    nll_sum: f64,
    inside_1sigma: Vec<u64>,
    inside_2sigma: Vec<u64>,
    samples: u64,
    lat: ClassCounts,
    lon: ClassCounts,
    peak_accel_fused: Vec<f32>,
    peak_accel_modes: Vec<f32>,
    flips_predicted: u64,
    flips_true: u64,
    /// Per crossing event: its direction and the largest lead (future steps) at which a sample
    /// gave P(direction) > 0.5 at the crossing step.
    crossings: HashMap<(u32, u32, i64), Option<usize>>,
}

/// Precision and recall per class (None where the class was never predicted / never true),
/// true steps per class, and the expected calibration error of the top-class probability.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ClassReport {
    pub precision: Vec<Option<f64>>,
    pub recall: Vec<Option<f64>>,
    pub support: Vec<u64>,
    /// Expected calibration error: sum over 10 confidence bins of (share of steps) *
    /// |mean confidence - accuracy|, 0 for perfectly calibrated probabilities.
    pub ece: f64,
}

/// How early lane changes are seen coming.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Anticipation {
    /// Lane crossings of targets that fall inside at least one sample's future.
    pub events: u64,
    /// Crossings for which some sample before them gave P(that direction) > 0.5 at the
    /// crossing step.
    pub detected: u64,
    /// Mean and median over the detected crossings of the earliest such lead, seconds before
    /// the crossing (at the samples' stride: 1 s by default).
    pub anticipation_s_mean: Option<f64>,
    pub anticipation_s_median: Option<f64>,
}

/// Smoothness along the horizon. The peak lateral acceleration of a trajectory is the largest
/// |y(k+1) - 2 y(k) + y(k-1)| / dt^2 over its steps; a jump is a second difference above
/// [`LATERAL_JUMP_M`].
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Smoothness {
    /// 95th percentile over samples of the fused trajectory's peak lateral acceleration, m/s^2.
    pub fused_peak_lateral_accel_p95: f64,
    /// The same over all 9 mode trajectories of every sample.
    pub modes_peak_lateral_accel_p95: f64,
    pub fused_jump_share: f64,
    pub modes_jump_share: f64,
    /// Mean number of changes of the most probable lateral intention along one horizon.
    pub lateral_flips_per_sample: f64,
    /// The same for the true labels.
    pub true_lateral_flips_per_sample: f64,
}

/// The numbers `lanecast eval` prints; `--json` prints exactly this struct.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct EvalReport {
    pub samples: u64,
    /// Horizons of the per-horizon columns in seconds (every whole second of the future).
    pub horizon_s: Vec<f32>,
    /// RMSE (m) of the most probable mode's mean at each horizon.
    pub rmse_best_mode: Vec<f64>,
    /// RMSE (m) of the fused trajectory's mean.
    pub rmse_fused: Vec<f64>,
    /// RMSE (m) of constant-velocity extrapolation from the last observed velocity.
    pub rmse_constant_velocity: Vec<f64>,
    /// The fused and constant-velocity errors split by axis at each horizon: along the road
    /// (x, longitudinal) and across it (y, lateral), metres. Their squares sum to the
    /// squares of `rmse_fused` and `rmse_constant_velocity`.
    pub rmse_fused_longitudinal: Vec<f64>,
    pub rmse_fused_lateral: Vec<f64>,
    pub rmse_cv_longitudinal: Vec<f64>,
    pub rmse_cv_lateral: Vec<f64>,
    /// Mean negative log-likelihood (nats) of the true position under the fused Gaussian, per step.
    pub nll: f64,
    /// Share of future steps whose true position lies inside the fused 1-sigma ellipse
    /// (nominal [`NOMINAL_COVERAGE_1SIGMA`]), over all steps and at each horizon.
    pub coverage_1sigma: f64,
    pub coverage_1sigma_at: Vec<f64>,
    /// The same for the 2-sigma ellipse (nominal [`NOMINAL_COVERAGE_2SIGMA`]).
    pub coverage_2sigma: f64,
    pub coverage_2sigma_at: Vec<f64>,
    /// Fraction of future steps whose most probable lateral intention is the true one.
    pub lateral_accuracy: f64,
    pub longitudinal_accuracy: f64,
    /// Lateral accuracy of always predicting keep-lane (the majority class).
    pub lateral_keep_baseline: f64,
    /// Longitudinal accuracy of always predicting constant speed (the majority class).
    pub longitudinal_constant_baseline: f64,
    /// Classes keep, left, right.
    pub lateral: ClassReport,
    /// Classes constant, accelerate, decelerate.
    pub longitudinal: ClassReport,
    /// None where the samples came without their recordings (a sample cache).
    pub lane_change: Option<Anticipation>,
    pub smoothness: Smoothness,
}

impl Evaluator {
    pub fn new(future_steps: usize, dt: f32) -> Self {
        Self {
            dt,
            sq_best: vec![0.0; future_steps],
            sq_fused_axes: vec![[0.0; 2]; future_steps],
            sq_cv_axes: vec![[0.0; 2]; future_steps],
            nll_sum: 0.0,
            inside_1sigma: vec![0; future_steps],
            inside_2sigma: vec![0; future_steps],
            samples: 0,
            lat: ClassCounts::default(),
            lon: ClassCounts::default(),
            peak_accel_fused: Vec::new(),
            peak_accel_modes: Vec::new(),
            flips_predicted: 0,
            flips_true: 0,
            crossings: HashMap::new(),
        }
    }

    /// Adds one sample; `target_velocity` is the target's velocity at the current step,
    /// `crossing` the target's lane crossing inside the sample's future, if any.
    pub fn add(
        &mut self,
        pred: &GroupPrediction,
        truth: &GroupTruth,
        target_velocity: [f32; 2],
        crossing: Option<Crossing>,
    ) {
        let best = pred.modes.iter().max_by(|a, b| a.probability.total_cmp(&b.probability));
        for (k, &[x, y]) in truth.future_target.iter().enumerate().take(self.sq_fused_axes.len()) {
            let t = (k + 1) as f32 * self.dt;
            let cv = [target_velocity[0] * t, target_velocity[1] * t];
            add_axes(&mut self.sq_cv_axes[k], cv, [x, y]);
            add_axes(&mut self.sq_fused_axes[k], pred.fused[k].mu, [x, y]);
            if let Some(best) = best {
                self.sq_best[k] += squared_error(best.trajectory[k].mu, [x, y]);
            }
            self.nll_sum += bivariate_nll(&pred.fused[k], [x, y]);
            let d2 = mahalanobis_sq(&pred.fused[k], [x, y]);
            self.inside_1sigma[k] += u64::from(d2 <= 1.0);
            self.inside_2sigma[k] += u64::from(d2 <= 4.0);
            self.lat.add(&pred.lateral[k], usize::from(truth.lateral[k]));
            self.lon.add(&pred.longitudinal[k], usize::from(truth.longitudinal[k]));
        }
        self.add_smoothness(pred, truth);
        if let Some(c) = crossing {
            let p = pred.lateral.get(c.future_index).map_or(0.0, |p| p[usize::from(c.direction)]);
            let lead = (p > 0.5).then_some(c.future_index + 1);
            let entry = self.crossings.entry(c.event).or_insert(None);
            *entry = (*entry).max(lead);
        }
        self.samples += 1;
    }

    fn add_smoothness(&mut self, pred: &GroupPrediction, truth: &GroupTruth) {
        let inv_dt2 = 1.0 / (self.dt * self.dt);
        self.peak_accel_fused.push(peak_second_difference(&pred.fused) * inv_dt2);
        for m in &pred.modes {
            self.peak_accel_modes.push(peak_second_difference(&m.trajectory) * inv_dt2);
        }
        let predicted: Vec<usize> = pred.lateral.iter().map(argmax).collect();
        self.flips_predicted += predicted.windows(2).filter(|w| w[0] != w[1]).count() as u64;
        self.flips_true += truth.lateral.windows(2).filter(|w| w[0] != w[1]).count() as u64;
    }

    /// Adds the sums of `other` (same horizon and dt).
    pub fn merge(&mut self, other: Evaluator) {
        let add = |a: &mut Vec<f64>, b: &[f64]| a.iter_mut().zip(b).for_each(|(x, y)| *x += y);
        add(&mut self.sq_best, &other.sq_best);
        let add_axes = |a: &mut Vec<[f64; 2]>, b: &[[f64; 2]]| {
            a.iter_mut().zip(b).for_each(|(x, y)| *x = [x[0] + y[0], x[1] + y[1]])
        };
        add_axes(&mut self.sq_fused_axes, &other.sq_fused_axes);
        add_axes(&mut self.sq_cv_axes, &other.sq_cv_axes);
        let add_u = |a: &mut Vec<u64>, b: &[u64]| a.iter_mut().zip(b).for_each(|(x, y)| *x += y);
        add_u(&mut self.inside_1sigma, &other.inside_1sigma);
        add_u(&mut self.inside_2sigma, &other.inside_2sigma);
        self.nll_sum += other.nll_sum;
        self.samples += other.samples;
        self.lat.merge(&other.lat);
        self.lon.merge(&other.lon);
        self.peak_accel_fused.extend(other.peak_accel_fused);
        self.peak_accel_modes.extend(other.peak_accel_modes);
        self.flips_predicted += other.flips_predicted;
        self.flips_true += other.flips_true;
        for (event, lead) in other.crossings {
            let entry = self.crossings.entry(event).or_insert(None);
            *entry = (*entry).max(lead);
        }
    }

    /// Whether lane crossings were offered (samples with their recordings).
    fn anticipation(&self, with_crossings: bool) -> Option<Anticipation> {
        if !with_crossings {
            return None;
        }
        let mut leads: Vec<f64> =
            self.crossings.values().filter_map(|l| l.map(|s| s as f64 * f64::from(self.dt))).collect();
        leads.sort_by(f64::total_cmp);
        let mean = (!leads.is_empty()).then(|| leads.iter().sum::<f64>() / leads.len() as f64);
        Some(Anticipation {
            events: self.crossings.len() as u64,
            detected: leads.len() as u64,
            anticipation_s_mean: mean,
            anticipation_s_median: median(&leads),
        })
    }

    /// The report; `with_crossings` says whether [`Crossing`]s were offered to [`Evaluator::add`].
    pub fn report(&self, with_crossings: bool) -> EvalReport {
        let per_second = (1.0 / self.dt).round() as usize;
        let picks: Vec<usize> =
            (1..).map(|s| s * per_second - 1).take_while(|&k| k < self.sq_fused_axes.len()).collect();
        let n = self.samples.max(1) as f64;
        let steps = (self.samples as f64 * self.sq_fused_axes.len() as f64).max(1.0);
        let rmse = |sq: &[f64]| picks.iter().map(|&k| (sq[k] / n).sqrt()).collect();
        let rmse_total =
            |sq: &[[f64; 2]]| picks.iter().map(|&k| ((sq[k][0] + sq[k][1]) / n).sqrt()).collect();
        let rmse_axis =
            |sq: &[[f64; 2]], axis: usize| picks.iter().map(|&k| (sq[k][axis] / n).sqrt()).collect();
        let share_at = |c: &[u64]| picks.iter().map(|&k| c[k] as f64 / n).collect();
        let share = |c: &[u64]| c.iter().sum::<u64>() as f64 / steps;
        let jump_accel = LATERAL_JUMP_M / (self.dt * self.dt);
        let jumps = |v: &[f32]| v.iter().filter(|a| **a > jump_accel).count() as f64 / v.len().max(1) as f64;
        EvalReport {
            samples: self.samples,
            horizon_s: picks.iter().map(|&k| (k + 1) as f32 * self.dt).collect(),
            rmse_best_mode: rmse(&self.sq_best),
            rmse_fused: rmse_total(&self.sq_fused_axes),
            rmse_constant_velocity: rmse_total(&self.sq_cv_axes),
            rmse_fused_longitudinal: rmse_axis(&self.sq_fused_axes, 0),
            rmse_fused_lateral: rmse_axis(&self.sq_fused_axes, 1),
            rmse_cv_longitudinal: rmse_axis(&self.sq_cv_axes, 0),
            rmse_cv_lateral: rmse_axis(&self.sq_cv_axes, 1),
            nll: self.nll_sum / steps,
            coverage_1sigma: share(&self.inside_1sigma),
            coverage_1sigma_at: share_at(&self.inside_1sigma),
            coverage_2sigma: share(&self.inside_2sigma),
            coverage_2sigma_at: share_at(&self.inside_2sigma),
            lateral_accuracy: self.lat.accuracy(),
            longitudinal_accuracy: self.lon.accuracy(),
            lateral_keep_baseline: self.lat.class0_share(),
            longitudinal_constant_baseline: self.lon.class0_share(),
            lateral: self.lat.report(),
            longitudinal: self.lon.report(),
            lane_change: self.anticipation(with_crossings),
            smoothness: Smoothness {
                fused_peak_lateral_accel_p95: percentile(&self.peak_accel_fused, 0.95),
                modes_peak_lateral_accel_p95: percentile(&self.peak_accel_modes, 0.95),
                fused_jump_share: jumps(&self.peak_accel_fused),
                modes_jump_share: jumps(&self.peak_accel_modes),
                lateral_flips_per_sample: self.flips_predicted as f64 / n,
                true_lateral_flips_per_sample: self.flips_true as f64 / n,
            },
        }
    }
}

fn peak_second_difference(traj: &[Gaussian2]) -> f32 {
    traj.windows(3).map(|w| (w[2].mu[1] - 2.0 * w[1].mu[1] + w[0].mu[1]).abs()).fold(0.0, f32::max)
}

fn percentile(values: &[f32], q: f64) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    let mut v = values.to_vec();
    v.sort_by(f32::total_cmp);
    let i = ((v.len() - 1) as f64 * q).round() as usize;
    f64::from(v[i])
}

fn median(sorted: &[f64]) -> Option<f64> {
    match sorted.len() {
        0 => None,
        n if n % 2 == 1 => Some(sorted[n / 2]),
        n => Some((sorted[n / 2 - 1] + sorted[n / 2]) / 2.0),
    }
}

fn add_axes(sum: &mut [f64; 2], a: [f32; 2], b: [f32; 2]) {
    for (s, (p, t)) in sum.iter_mut().zip(a.iter().zip(b)) {
        *s += f64::from(p - t).powi(2);
    }
}

fn squared_error(a: [f32; 2], b: [f32; 2]) -> f64 {
    let (dx, dy) = (f64::from(a[0] - b[0]), f64::from(a[1] - b[1]));
    dx * dx + dy * dy
}

fn argmax(p: &[f32; CLASSES]) -> usize {
    (0..CLASSES).max_by(|&a, &b| p[a].total_cmp(&p[b])).unwrap_or(0)
}

/// Squared Mahalanobis distance of `y` from the Gaussian: the ellipse of "k sigma" is d^2 <= k^2.
pub fn mahalanobis_sq(g: &Gaussian2, y: [f32; 2]) -> f64 {
    let (sx, sy, rho) = (f64::from(g.sigma[0]), f64::from(g.sigma[1]), f64::from(g.rho));
    let zx = f64::from(y[0] - g.mu[0]) / sx;
    let zy = f64::from(y[1] - g.mu[1]) / sy;
    (zx * zx - 2.0 * rho * zx * zy + zy * zy) / (1.0 - rho * rho)
}

/// -log N(y; mu, Sigma) of a bivariate Gaussian (eq. 35 with the correct cross term).
pub fn bivariate_nll(g: &Gaussian2, y: [f32; 2]) -> f64 {
    let (sx, sy, rho) = (f64::from(g.sigma[0]), f64::from(g.sigma[1]), f64::from(g.rho));
    (2.0 * std::f64::consts::PI * sx * sy * (1.0 - rho * rho).sqrt()).ln() + mahalanobis_sq(g, y) / 2.0
}

fn fmt_opt(v: Option<f64>) -> String {
    v.map_or_else(|| "-".to_string(), |v| format!("{v:.2}"))
}

impl ClassReport {
    fn line(&self, names: [&str; CLASSES]) -> String {
        let cells: Vec<String> = (0..CLASSES)
            .map(|c| format!("{} {}/{}", names[c], fmt_opt(self.precision[c]), fmt_opt(self.recall[c])))
            .collect();
        format!("  precision/recall {}; ECE {:.3}", cells.join(", "), self.ece)
    }
}

impl EvalReport {
    /// The table `lanecast eval` prints.
    pub fn table(&self) -> String {
        let mut out = format!("{} samples\n{:<24}", self.samples, "RMSE (m) at");
        for h in &self.horizon_s {
            out += &format!("{:>8}", format!("{h:.0} s"));
        }
        for (name, row) in [
            ("GIMTP most probable mode", &self.rmse_best_mode),
            ("GIMTP fused", &self.rmse_fused),
            ("constant velocity", &self.rmse_constant_velocity),
            ("  fused, along the road", &self.rmse_fused_longitudinal),
            ("  fused, across it", &self.rmse_fused_lateral),
            ("  CV, along the road", &self.rmse_cv_longitudinal),
            ("  CV, across it", &self.rmse_cv_lateral),
        ] {
            out += &format!("\n{name:<24}");
            for v in row {
                out += &format!("{v:>8.2}");
            }
        }
        out += &format!(
            "\nNLL (fused, nats/step) {:.3}; inside the 1-sigma ellipse {:.3} (nominal {:.3}), 2-sigma {:.3} (nominal {:.3})",
            self.nll, self.coverage_1sigma, NOMINAL_COVERAGE_1SIGMA, self.coverage_2sigma, NOMINAL_COVERAGE_2SIGMA
        );
        out += &format!(
            "\nlateral intention accuracy {:.3} (always keep-lane: {:.3})\n{}",
            self.lateral_accuracy,
            self.lateral_keep_baseline,
            self.lateral.line(["keep", "left", "right"])
        );
        out += &format!(
            "\nlongitudinal intention accuracy {:.3} (always constant: {:.3})\n{}",
            self.longitudinal_accuracy,
            self.longitudinal_constant_baseline,
            self.longitudinal.line(["constant", "accelerate", "decelerate"])
        );
        if let Some(a) = &self.lane_change {
            out += &format!(
                "\nlane changes: {} crossings inside a 5 s future, {} seen coming (P > 0.5), on average {} s ahead (median {} s)",
                a.events,
                a.detected,
                fmt_opt(a.anticipation_s_mean),
                fmt_opt(a.anticipation_s_median)
            );
        }
        let s = &self.smoothness;
        out += &format!(
            "\nhorizon smoothness: peak lateral acceleration p95 fused {:.2}, modes {:.2} m/s^2; jumps fused {:.1} %, modes {:.1} %; lateral intention flips per sample {:.2} (labels {:.2})\n",
            s.fused_peak_lateral_accel_p95,
            s.modes_peak_lateral_accel_p95,
            100.0 * s.fused_jump_share,
            100.0 * s.modes_jump_share,
            s.lateral_flips_per_sample,
            s.true_lateral_flips_per_sample
        );
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nll_of_a_standard_gaussian_at_its_mean() {
        let g = Gaussian2 { mu: [0.0; 2], sigma: [1.0; 2], rho: 0.0 };
        // -log(1 / (2 pi)) = ln(2 pi) = 1.8378770664
        assert!((bivariate_nll(&g, [0.0, 0.0]) - 1.837_877_066_4).abs() < 1e-9);
        // One sigma off in x adds 1/2.
        assert!((bivariate_nll(&g, [1.0, 0.0]) - 2.337_877_066_4).abs() < 1e-9);
    }

    /// sx = 1, sy = 2, rho = 0.5, offset (1, 2): zx = 1, zy = 1, (1 - 1 + 1) / 0.75 = 4/3.
    #[test]
    fn mahalanobis_by_hand() {
        let g = Gaussian2 { mu: [0.0; 2], sigma: [1.0, 2.0], rho: 0.5 };
        assert!((mahalanobis_sq(&g, [1.0, 2.0]) - 4.0 / 3.0).abs() < 1e-9);
    }

    /// Predictions with confidence 0.8 that are right 80 % of the time are calibrated;
    /// precision and recall from a hand-made confusion matrix.
    #[test]
    fn class_counts_by_hand() {
        let mut c = ClassCounts::default();
        for i in 0..10 {
            c.add(&[0.8, 0.1, 0.1], if i < 8 { 0 } else { 1 });
        }
        c.add(&[0.1, 0.1, 0.8], 2);
        c.add(&[0.1, 0.1, 0.8], 1);
        let r = c.report();
        assert_eq!(r.support, vec![8, 3, 1]);
        assert_eq!(r.precision, vec![Some(0.8), None, Some(0.5)]);
        assert_eq!(r.recall, vec![Some(1.0), Some(0.0), Some(1.0)]);
        // Bin 0.8: 12 steps, mean confidence 0.8, accuracy 9/12 = 0.75 -> ECE 0.05.
        assert!((r.ece - 0.05).abs() < 1e-6, "{}", r.ece); // 0.8f32 is 0.80000001 in f64
        assert!((c.accuracy() - 0.75).abs() < 1e-12);
        assert!((c.class0_share() - 8.0 / 12.0).abs() < 1e-12);
    }

    #[test]
    fn percentile_and_median() {
        let v: Vec<f32> = (0..=100).map(|i| i as f32).collect();
        assert_eq!(percentile(&v, 0.95), 95.0);
        assert_eq!(median(&[1.0, 2.0, 4.0]), Some(2.0));
        assert_eq!(median(&[1.0, 3.0]), Some(2.0));
        assert_eq!(median(&[]), None);
    }
}
