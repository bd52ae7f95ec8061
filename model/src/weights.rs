//! Weights I/O: safetensors with the config, feature statistics and provenance in
//! `__metadata__`, strict validation on load, and a deterministic seeded initialisation.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use candle_core::{DType, Device, Tensor, Var};
use candle_nn::{VarBuilder, VarMap};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use safetensors::tensor::{Dtype, TensorView};
use safetensors::SafeTensors;

use crate::config::GimtpConfig;
use crate::error::{ModelError, Result};
use crate::model::{expected_tensors, Gimtp};
use crate::stats::FeatureStats;

/// Value of the `format` metadata key.
pub const FORMAT_NAME: &str = "lanecast-gimtp";
/// Value of the `format_version` metadata key written by this crate.
pub const FORMAT_VERSION: u32 = 1;

/// Metadata keys of a weights file.
pub mod keys {
    /// Format name, [`super::FORMAT_NAME`].
    pub const FORMAT: &str = "format";
    /// Format version.
    pub const FORMAT_VERSION: &str = "format_version";
    /// `GimtpConfig` as JSON.
    pub const CONFIG: &str = "config";
    /// Hex FNV-1a of the config JSON (informative).
    pub const CONFIG_HASH: &str = "config_hash";
    /// `FeatureStats` as JSON.
    pub const FEATURE_STATS: &str = "feature_stats";
    /// Free-form provenance map as JSON (data, seed, epochs, commit, created, ...).
    pub const PROVENANCE: &str = "provenance";
}

fn werr<T>(m: impl Into<String>) -> Result<T> {
    Err(ModelError::Weights(m.into()))
}

/// Initial value of one parameter: biases zero, `fusion.w_map` uniform in +-0.1, every other
/// weight uniform in +-1/sqrt(fan_in) (fan_in = last dimension, PyTorch's Linear default bound).
fn seeded_values(name: &str, shape: &[usize], rng: &mut StdRng) -> Vec<f32> {
    let n: usize = shape.iter().product();
    if name.ends_with("bias") || name.contains(".bias_") {
        return vec![0.0; n];
    }
    let bound = if name.ends_with("w_map") {
        0.1
    } else {
        1.0 / (shape.last().copied().unwrap_or(1).max(1) as f32).sqrt()
    };
    (0..n).map(|_| rng.random_range(-bound..bound)).collect()
}

fn lock_err<T>(_: T) -> ModelError {
    ModelError::Config("poisoned var map".into())
}

impl Gimtp {
    /// A trainable model initialised deterministically from `seed`: the same seed gives the same
    /// weights bit for bit (parameters are drawn from a `StdRng` in sorted name order).
    pub fn init_seeded(cfg: &GimtpConfig, seed: u64) -> Result<Self> {
        cfg.validate()?;
        let mut rng = StdRng::seed_from_u64(seed);
        let varmap = VarMap::new();
        {
            let mut data = varmap.data().lock().map_err(lock_err)?;
            for (name, shape) in expected_tensors(cfg)? {
                let v = seeded_values(&name, &shape, &mut rng);
                let t = Tensor::from_vec(v, shape, &Device::Cpu)?;
                data.insert(name, Var::from_tensor(&t)?);
            }
        }
        Self::new_trainable(cfg, varmap)
    }

    /// Loads a model for inference from the bytes of a weights file.
    pub fn from_safetensors_bytes(bytes: &[u8]) -> Result<Self> {
        Self::load(bytes, false)
    }

    /// Loads a model whose parameters are trainable variables (for fine-tuning).
    pub fn from_safetensors_bytes_trainable(bytes: &[u8]) -> Result<Self> {
        Self::load(bytes, true)
    }

    /// Loads a model for inference from a weights file.
    pub fn from_file(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let bytes = std::fs::read(path)
            .map_err(|source| ModelError::Io { path: path.display().to_string(), source })?;
        Self::from_safetensors_bytes(&bytes)
    }

    fn load(bytes: &[u8], trainable: bool) -> Result<Self> {
        let meta = read_metadata(bytes)?;
        let st = SafeTensors::deserialize(bytes)
            .map_err(|e| ModelError::Weights(format!("not a safetensors file: {e}")))?;
        let tensors = check_tensors(&meta.config, &st)?;
        let model = if trainable {
            let varmap = VarMap::new();
            {
                let mut data = varmap.data().lock().map_err(lock_err)?;
                for (name, t) in tensors {
                    data.insert(name, Var::from_tensor(&t)?);
                }
            }
            Self::new_trainable(&meta.config, varmap)?
        } else {
            let vb = VarBuilder::from_tensors(tensors, DType::F32, &Device::Cpu);
            Self::new(&meta.config, vb)?
        };
        Ok(model.with_feature_stats(meta.stats)?.with_provenance(meta.provenance))
    }

    /// Serialises the model with `provenance` (merged over the model's own provenance).
    pub fn to_safetensors_bytes(&self, provenance: &BTreeMap<String, String>) -> Result<Vec<u8>> {
        let mut prov = self.provenance().clone();
        prov.extend(provenance.iter().map(|(k, v)| (k.clone(), v.clone())));
        let mut meta = HashMap::new();
        meta.insert(keys::FORMAT.to_string(), FORMAT_NAME.to_string());
        meta.insert(keys::FORMAT_VERSION.to_string(), FORMAT_VERSION.to_string());
        meta.insert(keys::CONFIG.to_string(), self.config().to_json());
        meta.insert(keys::CONFIG_HASH.to_string(), format!("{:016x}", self.config().config_hash()));
        meta.insert(keys::FEATURE_STATS.to_string(), to_json(self.feature_stats())?);
        meta.insert(keys::PROVENANCE.to_string(), to_json(&prov)?);
        let mut raw: Vec<(String, Vec<usize>, Vec<u8>)> = Vec::new();
        for (name, t) in self.named_parameters() {
            let v: Vec<f32> = t.flatten_all()?.to_vec1()?;
            raw.push((name.clone(), t.dims().to_vec(), v.iter().flat_map(|x| x.to_le_bytes()).collect()));
        }
        let mut views = Vec::with_capacity(raw.len());
        for (name, shape, data) in &raw {
            let view = TensorView::new(Dtype::F32, shape.clone(), data)
                .map_err(|e| ModelError::Weights(format!("{name}: {e}")))?;
            views.push((name.clone(), view));
        }
        safetensors::tensor::serialize(views, Some(meta))
            .map_err(|e| ModelError::Weights(format!("serialise: {e}")))
    }

    /// Writes the weights file to `path`.
    pub fn save(&self, path: impl AsRef<Path>, provenance: &BTreeMap<String, String>) -> Result<()> {
        let path = path.as_ref();
        let bytes = self.to_safetensors_bytes(provenance)?;
        std::fs::write(path, bytes)
            .map_err(|source| ModelError::Io { path: path.display().to_string(), source })
    }
}

fn to_json<T: serde::Serialize>(v: &T) -> Result<String> {
    serde_json::to_string(v).map_err(|e| ModelError::Weights(format!("metadata to json: {e}")))
}

/// The parsed `__metadata__` of a weights file.
#[derive(Debug, Clone)]
pub struct WeightsMetadata {
    /// Format version.
    pub format_version: u32,
    /// Model configuration.
    pub config: GimtpConfig,
    /// Feature normalisation statistics.
    pub stats: FeatureStats,
    /// Provenance map.
    pub provenance: BTreeMap<String, String>,
}

/// Reads and validates the `__metadata__` of a weights file.
pub fn read_metadata(bytes: &[u8]) -> Result<WeightsMetadata> {
    let (_, meta) = SafeTensors::read_metadata(bytes)
        .map_err(|e| ModelError::Weights(format!("not a safetensors file: {e}")))?;
    let Some(map) = meta.metadata() else {
        return werr("the file has no __metadata__ (config, feature_stats, format_version are required)");
    };
    let get =
        |k: &str| map.get(k).ok_or_else(|| ModelError::Weights(format!("metadata key `{k}` is missing")));
    if get(keys::FORMAT)? != FORMAT_NAME {
        return werr(format!("metadata `format` is `{}`, expected `{FORMAT_NAME}`", get(keys::FORMAT)?));
    }
    let version: u32 = get(keys::FORMAT_VERSION)?
        .parse()
        .map_err(|_| ModelError::Weights("metadata `format_version` is not a number".into()))?;
    if version != FORMAT_VERSION {
        return werr(format!(
            "format_version {version} is not supported (this build reads {FORMAT_VERSION})"
        ));
    }
    let config: GimtpConfig = serde_json::from_str(get(keys::CONFIG)?)
        .map_err(|e| ModelError::Weights(format!("metadata `config` is not a valid GimtpConfig: {e}")))?;
    config.validate()?;
    let stats: FeatureStats = serde_json::from_str(get(keys::FEATURE_STATS)?)
        .map_err(|e| ModelError::Weights(format!("metadata `feature_stats` is invalid: {e}")))?;
    stats.validate()?;
    let provenance = match map.get(keys::PROVENANCE) {
        Some(p) => serde_json::from_str(p)
            .map_err(|e| ModelError::Weights(format!("metadata `provenance` is not a string map: {e}")))?,
        None => BTreeMap::new(),
    };
    Ok(WeightsMetadata { format_version: version, config, stats, provenance })
}

/// Checks every expected tensor's presence, dtype and shape, rejects extras, and converts.
fn check_tensors(cfg: &GimtpConfig, st: &SafeTensors) -> Result<HashMap<String, Tensor>> {
    let expected = expected_tensors(cfg)?;
    let mut out = HashMap::with_capacity(expected.len());
    for (name, shape) in &expected {
        let view = st.tensor(name).map_err(|_| {
            ModelError::Weights(format!("missing tensor `{name}` (expected shape {shape:?})"))
        })?;
        if view.dtype() != Dtype::F32 {
            return werr(format!("tensor `{name}` has dtype {:?}, expected F32", view.dtype()));
        }
        if view.shape() != shape.as_slice() {
            return werr(format!("tensor `{name}` has shape {:?}, expected {shape:?}", view.shape()));
        }
        let data: Vec<f32> =
            view.data().chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
        out.insert(name.clone(), Tensor::from_vec(data, shape.clone(), &Device::Cpu)?);
    }
    let mut extra: Vec<&str> = st.names().into_iter().filter(|n| !out.contains_key(*n)).collect();
    extra.sort();
    if let Some(first) = extra.first() {
        return werr(format!(
            "unexpected tensor `{first}` ({} unknown in total) for this config",
            extra.len()
        ));
    }
    Ok(out)
}
