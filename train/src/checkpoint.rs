//! What a training run leaves in its output directory, written so an interruption at any
//! moment leaves the last good state intact: every file goes to a temporary name in the same
//! directory, is synced, and is renamed over the old one.
//!
//! - `state.safetensors`: the resume point after the last finished epoch, in one file: the
//!   parameters (`param.<name>`), Adam's moments (`adam_m.<name>`, `adam_v.<name>`) and, in the
//!   metadata, the feature statistics, the provenance and [`TrainState`] (step, learning rate,
//!   best score, and the identity of the run that a resume must match).
//! - `last.safetensors`, `best.safetensors`: ordinary weights files (`lanecast eval` reads them).

use std::collections::{BTreeMap, HashMap};
use std::io::Write;
use std::path::Path;

use candle_core::{Device, Tensor};
use lanecast_model::{FeatureStats, GimtpConfig, LossConfig};
use safetensors::tensor::{Dtype, TensorView};
use safetensors::SafeTensors;
use serde::{Deserialize, Serialize};

use crate::trainer::TrainError;

/// The metadata key of [`TrainState`] in `state.safetensors`.
pub const STATE_KEY: &str = "lanecast_train_state";
const STATS_KEY: &str = "feature_stats";
const PROVENANCE_KEY: &str = "provenance";

/// What defines a run: a resume must match it field for field (only `epochs` may change).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunIdentity {
    pub config: GimtpConfig,
    pub loss: LossConfig,
    pub batch_size: usize,
    pub learning_rate: f64,
    pub lr_decay: f64,
    pub clip_norm: f64,
    pub seed: u64,
    pub samples_per_epoch: Option<usize>,
    /// Training samples (named so a different count is reported before the fingerprint) and an FNV-1a fingerprint of their (recording, target, frame) keys.
    pub data_count: usize,
    pub data_fingerprint: String,
    /// The fingerprint of the weights the run started from (`--init`); absent for a seeded start.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub init: Option<String>,
}

/// The score of the best checkpoint so far: NLL-stage epochs beat MSE-stage ones (their
/// variances are trained), then the lower mean fused validation RMSE wins.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Best {
    pub epoch: usize,
    pub nll_stage: bool,
    pub val_rmse_fused_mean: f64,
}

impl Best {
    pub fn beats(&self, other: Option<&Best>) -> bool {
        match other {
            None => true,
            Some(o) if self.nll_stage != o.nll_stage => self.nll_stage,
            Some(o) => self.val_rmse_fused_mean < o.val_rmse_fused_mean,
        }
    }
}

/// Progress of a run after its last finished epoch.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainState {
    /// Finished epochs; the next epoch to train has this index.
    pub epochs_done: usize,
    pub optimiser_steps: usize,
    /// Learning rate for the next epoch.
    pub learning_rate: f64,
    pub best: Option<Best>,
    pub run: RunIdentity,
}

/// Writes `bytes` to `path` through `path.tmp`, synced, then renamed over `path`.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), TrainError> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = std::path::PathBuf::from(tmp);
    let io = |p: &Path, source| TrainError::Io { path: p.display().to_string(), source };
    let mut file = std::fs::File::create(&tmp).map_err(|e| io(&tmp, e))?;
    file.write_all(bytes).map_err(|e| io(&tmp, e))?;
    file.sync_all().map_err(|e| io(&tmp, e))?;
    drop(file);
    std::fs::rename(&tmp, path).map_err(|e| io(path, e))
}

/// The resume point: parameters and moments as f32 tensors, the rest as metadata.
pub fn state_bytes(
    state: &TrainState,
    params: &[(String, Tensor)],
    moments: &[(String, Tensor)],
    stats: &FeatureStats,
    provenance: &BTreeMap<String, String>,
) -> Result<Vec<u8>, TrainError> {
    let json =
        |v: &dyn erased::Json| v.to_json().map_err(|e| TrainError::Setup(format!("state to json: {e}")));
    let meta = HashMap::from([
        (STATE_KEY.to_string(), json(state)?),
        (STATS_KEY.to_string(), json(stats)?),
        (PROVENANCE_KEY.to_string(), json(provenance)?),
    ]);
    let mut raw = Vec::with_capacity(params.len() + moments.len());
    for (name, t) in params
        .iter()
        .map(|(n, t)| (format!("param.{n}"), t))
        .chain(moments.iter().map(|(n, t)| (n.clone(), t)))
    {
        let v: Vec<f32> = t.flatten_all()?.to_vec1()?;
        raw.push((name, t.dims().to_vec(), v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>()));
    }
    let mut views = Vec::with_capacity(raw.len());
    for (name, shape, data) in &raw {
        let view = TensorView::new(Dtype::F32, shape.clone(), data)
            .map_err(|e| TrainError::Setup(format!("state tensor {name}: {e}")))?;
        views.push((name.clone(), view));
    }
    safetensors::tensor::serialize(views, Some(meta)).map_err(|e| TrainError::Setup(format!("state: {e}")))
}

/// A resume point read back: state, parameters by model name, moments by `adam_*` name.
#[derive(Debug)]
pub struct Loaded {
    pub state: TrainState,
    pub params: HashMap<String, Tensor>,
    pub moments: HashMap<String, Tensor>,
    pub stats: FeatureStats,
    pub provenance: BTreeMap<String, String>,
}

/// Reads `state.safetensors`; `path` names the file in every error.
pub fn read_state(path: &Path) -> Result<Loaded, TrainError> {
    let bad = |m: String| TrainError::Setup(format!("{}: {m}", path.display()));
    let bytes =
        std::fs::read(path).map_err(|source| TrainError::Io { path: path.display().to_string(), source })?;
    let (_, meta) =
        SafeTensors::read_metadata(&bytes).map_err(|e| bad(format!("not a training state: {e}")))?;
    let map = meta.metadata().clone().unwrap_or_default();
    let get = |k: &str| map.get(k).ok_or_else(|| bad(format!("metadata `{k}` is missing")));
    let state: TrainState =
        serde_json::from_str(get(STATE_KEY)?).map_err(|e| bad(format!("`{STATE_KEY}` is invalid: {e}")))?;
    let stats: FeatureStats =
        serde_json::from_str(get(STATS_KEY)?).map_err(|e| bad(format!("`{STATS_KEY}` is invalid: {e}")))?;
    let provenance = serde_json::from_str(get(PROVENANCE_KEY)?)
        .map_err(|e| bad(format!("`{PROVENANCE_KEY}` is invalid: {e}")))?;
    let st = SafeTensors::deserialize(&bytes).map_err(|e| bad(format!("not a training state: {e}")))?;
    let (mut params, mut moments) = (HashMap::new(), HashMap::new());
    for (name, view) in st.tensors() {
        if view.dtype() != Dtype::F32 {
            return Err(bad(format!("tensor `{name}` is {:?}, expected F32", view.dtype())));
        }
        let data: Vec<f32> =
            view.data().chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
        let t = Tensor::from_vec(data, view.shape().to_vec(), &Device::Cpu)?;
        match name.strip_prefix("param.") {
            Some(param) => params.insert(param.to_string(), t),
            None => moments.insert(name, t),
        };
    }
    Ok(Loaded { state, params, moments, stats, provenance })
}

/// The first field where `recorded` and `now` differ, as `path: recorded vs now`.
pub fn first_difference<T: Serialize>(recorded: &T, now: &T) -> Option<String> {
    first_difference_in("the checkpoint", recorded, now)
}

/// [`first_difference`] with `source` naming where `recorded` comes from ("the file", ...).
pub fn first_difference_in<T: Serialize>(source: &str, recorded: &T, now: &T) -> Option<String> {
    let (a, b) = (serde_json::to_value(recorded).ok()?, serde_json::to_value(now).ok()?);
    diff(source, "", &a, &b)
}

fn diff(source: &str, path: &str, a: &serde_json::Value, b: &serde_json::Value) -> Option<String> {
    match (a, b) {
        (serde_json::Value::Object(x), serde_json::Value::Object(y)) => {
            let mut keys: Vec<&String> = x.keys().chain(y.keys()).collect();
            keys.sort();
            keys.dedup();
            keys.into_iter().find_map(|k| {
                let p = if path.is_empty() { k.clone() } else { format!("{path}.{k}") };
                match (x.get(k), y.get(k)) {
                    (Some(u), Some(v)) => diff(source, &p, u, v),
                    (u, v) => Some(format!("`{p}` is {} in {source} and {} now", show(u), show(v))),
                }
            })
        }
        _ if a != b => Some(format!("`{path}` is {a} in {source} and {b} now")),
        _ => None,
    }
}

fn show(v: Option<&serde_json::Value>) -> String {
    v.map_or_else(|| "absent".to_string(), ToString::to_string)
}

mod erased {
    /// Serialises any metadata value to JSON text.
    pub trait Json {
        fn to_json(&self) -> serde_json::Result<String>;
    }
    impl<T: serde::Serialize> Json for T {
        fn to_json(&self) -> serde_json::Result<String> {
            serde_json::to_string(self)
        }
    }
}
