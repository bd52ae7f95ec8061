//! The evaluation suite (`lanecast eval --suite`): one network on every simulated test set,
//! each on a seed no training run uses, plus any recorded highD directory or NGSIM file,
//! with the full report of [`crate::metrics`] per set.

use std::path::{Path, PathBuf};

use lanecast_data::sim::profile::Profile;
use lanecast_data::sim::{simulate, SimConfig};
use lanecast_data::{highd, ngsim, DataError, Recording, SampleConfig};
use lanecast_model::{ModelError, Predictor};
use serde::Serialize;

use crate::eval::{evaluate_recordings, EvalOptions};
use crate::metrics::EvalReport;

/// Simulator seeds from here up are reserved for evaluation: training corpora use lower seeds.
pub const EVAL_SEED_BASE: u64 = 1000;

/// Where a test set comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum SetSource {
    /// Simulated on the fly (into a scratch directory, read back by the highD reader).
    Simulated(SimConfig),
    /// A directory of highD recordings.
    Highd(PathBuf),
    /// An NGSIM trajectory CSV.
    Ngsim(PathBuf),
}

/// One named test set.
#[derive(Debug, Clone, PartialEq)]
pub struct EvalSet {
    pub name: String,
    pub source: SetSource,
}

impl EvalSet {
    fn describe(&self) -> String {
        match &self.source {
            SetSource::Simulated(c) => format!(
                "simulated {} {} min, seed {}, {} lanes, {:.0} veh/h/lane, ramp {:.0} veh/h, {:.0} % trucks, {} sensor",
                c.label,
                c.minutes,
                c.seed,
                c.lanes,
                c.flow,
                c.ramp_flow,
                100.0 * c.truck_share,
                c.sensor.name()
            ),
            SetSource::Highd(p) => format!("highD {}", p.display()),
            SetSource::Ngsim(p) => format!("NGSIM {}", p.display()),
        }
    }
}

/// The simulated sets of the suite, `minutes` long each: the one list of them (`--sets`
/// chooses from it). The classic scene (the simulator without a profile, the scene the first
/// shipped weights were trained on) and one scene per named profile, each drawn from its own
/// seed above [`EVAL_SEED_BASE`], so no training corpus shares a scene, a driver or a sensor
/// draw with them.
pub fn simulated_sets(minutes: f32) -> Vec<EvalSet> {
    let seed = |k: u64| EVAL_SEED_BASE + k;
    let classic = SimConfig { minutes, seed: seed(1), recording: 101, ..SimConfig::default() };
    let mut sets = vec![EvalSet { name: "sim-classic".into(), source: SetSource::Simulated(classic) }];
    let named = Profile::ALL.into_iter().filter(|p| *p != Profile::Mixed);
    for (k, profile) in (2u64..).zip(named) {
        let cfg = SimConfig { minutes, ..profile.draw(seed(k), 100 + k as u32) };
        sets.push(EvalSet { name: format!("sim-{}", profile.name()), source: SetSource::Simulated(cfg) });
    }
    sets
}

/// Why the suite stopped.
#[derive(Debug, thiserror::Error)]
pub enum SuiteError {
    #[error("test set {set}: {source}")]
    Data { set: String, source: DataError },
    #[error("test set {set}: {source}")]
    Model { set: String, source: ModelError },
    #[error("test set {set}: no samples")]
    Empty { set: String },
}

/// One set's result.
#[derive(Debug, Clone, Serialize)]
pub struct SetReport {
    pub name: String,
    pub source: String,
    pub report: EvalReport,
}

/// What `lanecast eval --suite --json` prints.
#[derive(Debug, Clone, Serialize)]
pub struct SuiteReport {
    pub weights: String,
    pub sets: Vec<SetReport>,
}

/// Runs every set in order; `scratch` holds the simulated recordings while they are read.
/// `progress` hears the name of each set as it starts.
pub fn run_suite<P: Predictor + Sync + ?Sized>(
    model: &P,
    weights: &str,
    sets: &[EvalSet],
    opts: &EvalOptions,
    scratch: &Path,
    mut progress: impl FnMut(&EvalSet),
) -> Result<SuiteReport, SuiteError> {
    let cfg = model.config();
    let sample_cfg =
        SampleConfig { history: cfg.t_hist, future: cfg.f_fut, dt: cfg.dt, ..SampleConfig::default() };
    let mut out = Vec::with_capacity(sets.len());
    for set in sets {
        progress(set);
        let data_err = |source| SuiteError::Data { set: set.name.clone(), source };
        let recordings = load(&set.source, cfg.dt, &scratch.join(&set.name)).map_err(data_err)?;
        let report = evaluate_recordings(model, &recordings, &sample_cfg, opts)
            .map_err(|source| SuiteError::Model { set: set.name.clone(), source })?;
        if report.samples == 0 {
            return Err(SuiteError::Empty { set: set.name.clone() });
        }
        out.push(SetReport { name: set.name.clone(), source: set.describe(), report });
    }
    Ok(SuiteReport { weights: weights.to_string(), sets: out })
}

fn load(source: &SetSource, dt: f32, scratch: &Path) -> Result<Vec<Recording>, DataError> {
    match source {
        SetSource::Highd(dir) => highd::read_dir(dir, dt),
        SetSource::Ngsim(file) => ngsim::read_file(file, dt),
        SetSource::Simulated(cfg) => {
            simulate(cfg, scratch, &mut |_, _| {})?;
            let recordings = highd::read_dir(scratch, dt);
            let _ = std::fs::remove_dir_all(scratch);
            recordings
        }
    }
}

fn cell(v: Option<f64>, digits: usize) -> String {
    v.filter(|v| v.is_finite()).map_or_else(|| "-".to_string(), |v| format!("{v:.digits$}"))
}

impl SuiteReport {
    /// The suite as a markdown table, one row per set.
    pub fn table(&self) -> String {
        let mut out = String::from(
            "| set | samples | fused RMSE 1/2/3/4/5 s (m) | mode 5 s | CV 5 s | fused/CV 5 s | along / across the road 5 s, fused (CV) | NLL | in 1σ / 2σ (0.39 / 0.86) | lateral acc. (keep-lane) | lateral P/R left, right | lateral ECE | lane changes seen, s ahead | mode jumps |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
        );
        for s in &self.sets {
            let r = &s.report;
            let last = |v: &[f64]| v.last().copied();
            let fused: Vec<String> = r.rmse_fused.iter().map(|v| format!("{v:.2}")).collect();
            let ratio = last(&r.rmse_fused).zip(last(&r.rmse_constant_velocity)).map(|(a, b)| a / b);
            let pr =
                |c: usize| format!("{}/{}", cell(r.lateral.precision[c], 2), cell(r.lateral.recall[c], 2));
            let axes = format!(
                "{} ({}) / {} ({})",
                cell(last(&r.rmse_fused_longitudinal), 2),
                cell(last(&r.rmse_cv_longitudinal), 2),
                cell(last(&r.rmse_fused_lateral), 2),
                cell(last(&r.rmse_cv_lateral), 2)
            );
            let lc = r.lane_change.as_ref().map_or("-".to_string(), |a| {
                format!("{}/{}, {}", a.detected, a.events, cell(a.anticipation_s_mean, 1))
            });
            out += &format!(
                "| {} | {} | {} | {} | {} | {} | {} | {} | {} / {} | {:.3} ({:.3}) | {}, {} | {:.3} | {} | {:.1} % |\n",
                s.name,
                r.samples,
                fused.join(" "),
                cell(last(&r.rmse_best_mode), 2),
                cell(last(&r.rmse_constant_velocity), 2),
                cell(ratio, 2),
                axes,
                cell(Some(r.nll), 2),
                cell(Some(r.coverage_1sigma), 2),
                cell(Some(r.coverage_2sigma), 2),
                r.lateral_accuracy,
                r.lateral_keep_baseline,
                pr(1),
                pr(2),
                r.lateral.ece,
                lc,
                100.0 * r.smoothness.modes_jump_share
            );
        }
        out
    }
}
