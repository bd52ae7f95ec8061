//! The model side of the daemon: weights, wire -> staged input, the fast engine's forward pass,
//! staged output -> wire. Allocation-free once built: the session, the staging and every
//! answer are preallocated for `max_batch` groups.

use std::path::Path;
use std::sync::Arc;

use glam::Vec2;
use lanecast_engine::{EngineError, GroupOutput, Isa, Network, Session, SessionOptions, StagedGroup};
use lanecast_model::{config::fnv1a64, Gimtp, GimtpConfig, NodeState};
use lanecast_schema::{ModelLimits, Prediction, Status, VehicleGroup, F_MAX, N_MODES, N_NODES};
use lanecast_vocab::intention::mode_classes;

/// Where the loaded weights came from, for the start-up log and the status record.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum WeightsSource {
    /// `lanecast-weights`: the shipped default (weights/MODEL_CARD.md).
    Embedded,
    File(std::path::PathBuf),
}

impl std::fmt::Display for WeightsSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Embedded => write!(f, "embedded default weights (weights/MODEL_CARD.md)"),
            Self::File(p) => write!(f, "weights file {}", p.display()),
        }
    }
}

/// How the engine is sized and run (from the daemon's config).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EngineOptions {
    /// Groups per forward pass; everything is preallocated for it.
    pub max_batch: usize,
    /// 1, or 2: the serving thread and one compute worker, each on half of a batch.
    pub compute_threads: usize,
    /// Pin the compute worker to this CPU.
    pub worker_cpu: Option<usize>,
}

impl Default for EngineOptions {
    fn default() -> Self {
        Self { max_batch: 64, compute_threads: 1, worker_cpu: None }
    }
}

/// A loaded model and what the server needs to know about it.
pub struct Engine {
    session: Session,
    source: WeightsSource,
    model_version: u64,
    /// [`GimtpConfig::config_hash`], computed once (it serialises the config).
    config_hash: u64,
    limits: ModelLimits,
    /// The answers of the last [`Engine::predict_batch`] (`max_batch` preallocated).
    out: Vec<Prediction>,
    /// Row of `out` of each staged group of the chunk in flight (`max_batch` long: a chunk
    /// stages at most that many).
    rows: Vec<usize>,
    /// The first group the network refused since [`Engine::take_refused`]: target id, why.
    refused: Option<(u64, String)>,
}

impl std::fmt::Debug for Engine {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Engine")
            .field("source", &self.source)
            .field("model_version", &self.model_version)
            .field("limits", &self.limits)
            .field("session", &self.session)
            .finish_non_exhaustive()
    }
}

/// The sample period in whole nanoseconds, exactly: `dt` is an f32 (0.2 is stored as
/// 0.200000003), so it is read back as the shortest decimal that round-trips (f32's `Display`),
/// which is the value the config was written with.
pub fn sample_period_ns(dt: f32) -> u64 {
    let text = dt.to_string();
    let (int, frac) = text.split_once('.').unwrap_or((&text, ""));
    let digits: String = frac.chars().chain(std::iter::repeat('0')).take(9).collect();
    let whole: u64 = int.parse().unwrap_or(0);
    whole * 1_000_000_000 + digits.parse::<u64>().unwrap_or(0)
}

impl Engine {
    /// The model of `--weights PATH`, else the shipped default weights, with default options.
    pub fn load(weights: Option<&Path>) -> Result<Self, EngineError> {
        Self::load_with(weights, &EngineOptions::default())
    }

    /// [`Engine::load`] sized and threaded by `opts`.
    pub fn load_with(weights: Option<&Path>, opts: &EngineOptions) -> Result<Self, EngineError> {
        let (model, source, model_version) = load_model(weights)?;
        Self::new(&model, source, model_version, opts)
    }

    /// Packs `model` for this CPU's kernels and preallocates everything for `opts.max_batch`.
    pub fn new(
        model: &Gimtp,
        source: WeightsSource,
        model_version: u64,
        opts: &EngineOptions,
    ) -> Result<Self, EngineError> {
        let net = Arc::new(Network::from_model(model, Isa::detect())?);
        let session_opts = SessionOptions {
            max_batch: opts.max_batch,
            threads: opts.compute_threads.max(1),
            chunk: None,
            worker_cpu: opts.worker_cpu,
        };
        let session = Session::new(net, &session_opts)?;
        let cfg = model.config();
        let limits = ModelLimits {
            history_steps: cfg.t_hist,
            future_steps: cfg.f_fut.min(F_MAX),
            sample_period_ns: sample_period_ns(cfg.dt),
        };
        let config_hash = cfg.config_hash();
        let out = vec![Prediction::default(); opts.max_batch];
        let rows = vec![0; opts.max_batch];
        Ok(Self { session, source, model_version, config_hash, limits, out, rows, refused: None })
    }

    pub fn limits(&self) -> ModelLimits {
        self.limits
    }

    /// The first group since the last call that passed validation but not the network's own
    /// input checks (answered `Internal`, alone): its target id and the reason, for the log.
    pub fn take_refused(&mut self) -> Option<(u64, String)> {
        self.refused.take()
    }

    pub fn model_version(&self) -> u64 {
        self.model_version
    }

    pub fn config_hash(&self) -> u64 {
        self.config_hash
    }

    pub fn config(&self) -> &GimtpConfig {
        self.session.network().config()
    }

    pub fn source(&self) -> &WeightsSource {
        &self.source
    }

    /// The instruction set the kernels run with.
    pub fn isa(&self) -> Isa {
        self.session.network().isa()
    }

    /// One forward pass over a plausible synthetic group (a car at 25 m/s with every neighbour
    /// slot filled), which must be answered `Ok`: at start it warms the engine up (its first
    /// batch is several times slower than the next), at a reload it proves the new weights
    /// answer finite outputs.
    pub fn self_check(&mut self) -> Result<(), EngineError> {
        let group = synthetic_group(self.limits);
        let answer = self.predict_batch(std::iter::once(&group))?[0];
        match answer.status() {
            Some(Status::Ok) => Ok(()),
            _ => Err(EngineError::Weights(
                "the self-check forward pass gave non-finite outputs (NaN or infinite weights?)".into(),
            )),
        }
    }

    /// One forward pass over validated groups, answered in full: one [`Prediction`] per group
    /// with the group's identity, the model version and every model output, status `Ok`, or
    /// `Internal` when an output is not finite (an `Ok` answer never carries a NaN or an
    /// infinity). The server fills in only the timing. No allocation for up to `max_batch`
    /// groups; more are run in `max_batch` chunks (and the answer buffer grows once).
    pub fn predict_batch<'a>(
        &mut self,
        groups: impl ExactSizeIterator<Item = &'a VehicleGroup>,
    ) -> Result<&[Prediction], EngineError> {
        let n = groups.len();
        if self.out.len() < n {
            self.out.resize(n, Prediction::default());
        }
        let (max, t_hist, dt) = (self.session.max_batch(), self.limits.history_steps, self.config().dt);
        let mut groups = groups;
        let mut done = 0;
        while done < n {
            let chunk = max.min(n - done);
            // Groups the network refuses are answered alone; the others are staged densely.
            let mut staged = 0;
            for (i, group) in groups.by_ref().take(chunk).enumerate() {
                let out = &mut self.out[done + i];
                set_identity(out, group, self.model_version);
                let staging = stage_group(&mut self.session.stage(staged)?, group, t_hist);
                match staging.and_then(|()| self.session.check_staged(staged)) {
                    Ok(()) => {
                        self.rows[staged] = done + i;
                        staged += 1;
                    }
                    Err(e) => {
                        *out = internal(out, self.model_version);
                        if self.refused.is_none() {
                            self.refused = Some((group.target_id, e.to_string()));
                        }
                    }
                }
            }
            self.session.run(staged)?;
            for s in 0..staged {
                let out = &mut self.out[self.rows[s]];
                match self.session.output(s) {
                    Some(answer) => fill_prediction(out, &answer, dt),
                    None => out.status = Status::Internal as u32,
                }
                if !out.is_finite() {
                    *out = internal(out, self.model_version);
                }
            }
            done += chunk;
        }
        Ok(&self.out[..n])
    }
}

/// An `Internal` answer with the identity of `out`, every output zeroed.
fn internal(out: &Prediction, model_version: u64) -> Prediction {
    Prediction {
        stream_id: out.stream_id,
        target_id: out.target_id,
        sequence: out.sequence,
        model_version,
        status: Status::Internal as u32,
        ..Prediction::default()
    }
}

/// The model of `weights` (else the embedded default), where it came from, and its model
/// version: the FNV-1a hash of the file's bytes.
pub fn load_model(weights: Option<&Path>) -> Result<(Gimtp, WeightsSource, u64), EngineError> {
    match weights {
        Some(path) => {
            let bytes = lanecast_model::weights::read_file(path)?;
            let model = Gimtp::from_safetensors_bytes(&bytes)?;
            Ok((model, WeightsSource::File(path.to_path_buf()), fnv1a64(&bytes)))
        }
        None => {
            let bytes = lanecast_weights::DEFAULT_SAFETENSORS;
            Ok((Gimtp::from_safetensors_bytes(bytes)?, WeightsSource::Embedded, fnv1a64(bytes)))
        }
    }
}

/// Wire group -> staged model input: the last `t_hist` steps, origin moved to the target at the
/// last step (the target-at-T frame), absent nodes zeroed, and the intention override.
pub fn stage_group(
    slot: &mut StagedGroup<'_>,
    group: &VehicleGroup,
    t_hist: usize,
) -> Result<(), EngineError> {
    let steps = group.steps();
    if steps.len() < t_hist {
        return Err(EngineError::Input(format!("{} history steps, the model needs {t_hist}", steps.len())));
    }
    let steps = &steps[steps.len() - t_hist..];
    let origin = steps.last().map_or(Vec2::ZERO, |nodes| Vec2::from(nodes[0].position));
    for (dst, nodes) in slot.history_mut().iter_mut().zip(steps) {
        *dst = std::array::from_fn::<NodeState, N_NODES, _>(|i| {
            let s = &nodes[i];
            if s.is_present() {
                NodeState {
                    pos: Vec2::from(s.position) - origin,
                    vel: Vec2::from(s.velocity),
                    class: s.class,
                    present: true,
                }
            } else {
                NodeState::default()
            }
        });
    }
    let o = &group.intention_override;
    if o.is_set() {
        let n = (o.n_steps as usize).min(F_MAX);
        slot.set_override(&o.lateral[..n], &o.longitudinal[..n])
    } else {
        slot.clear_override();
        Ok(())
    }
}

/// A car at 25 m/s in the middle of three lanes with a vehicle in every slot of the grid (one
/// a truck), for `limits.history_steps` steps: the group of [`Engine::self_check`]. Every slot
/// filled, so the check runs every part of the network (a lone car never reaches the future
/// encoder's neighbour terms).
fn synthetic_group(limits: ModelLimits) -> VehicleGroup {
    use lanecast_schema::{slot, VehicleClass, VehicleState};
    let steps = limits.history_steps.min(lanecast_schema::T_MAX);
    let mut group = VehicleGroup {
        target_id: 1,
        sample_period_ns: limits.sample_period_ns,
        n_steps: steps as u32,
        ..Default::default()
    };
    let dt = limits.sample_period_ns as f32 * 1e-9;
    for step in 0..steps {
        let t = dt * step as f32;
        for (node, &(lane, order)) in slot::GRID.iter().enumerate() {
            let speed = 25.0 + f32::from(lane);
            let (x, y) = (30.0 * f32::from(order) + speed * t, -3.6 * f32::from(lane));
            let class = if node == slot::RIGHT { VehicleClass::Truck } else { VehicleClass::Car };
            group.states[step][node] = VehicleState::new([x, y], [speed, 0.0], 4.6, 1.8, class);
        }
        group.timestamps_ns[step] = (step as u64 + 1) * limits.sample_period_ns;
    }
    group.node_ids = std::array::from_fn(|i| 1 + i as u64);
    group
}

/// The group's identity and the model version (the rest is filled by [`fill_prediction`]).
fn set_identity(out: &mut Prediction, group: &VehicleGroup, model_version: u64) {
    out.stream_id = group.stream_id;
    out.target_id = group.target_id;
    out.sequence = group.sequence;
    out.model_version = model_version;
}

/// Writes the engine's answer into `out` in place (status `Ok`; identity set beforehand).
pub fn fill_prediction(out: &mut Prediction, p: &GroupOutput<'_>, dt: f32) {
    out.status = Status::Ok as u32;
    out.error_code = 0;
    out.error_detail = [0; 3];
    out.error_value = 0.0;
    let n = p.lateral.len().min(F_MAX);
    out.n_steps = n as u32;
    out.sample_period_s = dt;
    out.lateral[..n].copy_from_slice(&p.lateral[..n]);
    out.longitudinal[..n].copy_from_slice(&p.longitudinal[..n]);
    for (dst, g) in out.fused.iter_mut().zip(p.fused()) {
        *dst = gaussian(g);
    }
    for (m, dst) in out.modes.iter_mut().enumerate().take(N_MODES) {
        let (lateral, longitudinal) = mode_classes(m);
        dst.lateral = lateral as u8;
        dst.longitudinal = longitudinal as u8;
        dst.probability = p.mode_probability[m];
        for (d, g) in dst.trajectory.iter_mut().zip(p.mode(m)) {
            *d = gaussian(g);
        }
    }
    out.interaction_history = p.interaction_history[0];
    out.interaction_future = p.interaction_future[0];
}

fn gaussian(r: &[f32; 5]) -> lanecast_schema::Gaussian2 {
    lanecast_schema::Gaussian2 { mu: [r[0], r[1]], sigma: [r[2], r[3]], rho: r[4] }
}

#[cfg(test)]
mod tests {
    use super::sample_period_ns;

    #[test]
    fn sample_period_is_exact() {
        assert_eq!(sample_period_ns(0.2), 200_000_000);
        assert_eq!(sample_period_ns(0.04), 40_000_000);
        assert_eq!(sample_period_ns(0.1), 100_000_000);
        assert_eq!(sample_period_ns(1.0), 1_000_000_000);
        assert_eq!(sample_period_ns(2.5), 2_500_000_000);
        assert_eq!((f64::from(0.2f32) * 1e9).round() as u64, 200_000_003, "the old way was off");
    }
}
