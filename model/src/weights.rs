//! Weights I/O: safetensors with the config, feature statistics and provenance in
//! `__metadata__`, strict validation on load, and a deterministic seeded initialisation.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use candle_core::{DType, Device, Shape, Tensor, Var};
use candle_nn::{var_builder::SimpleBackend, Init, VarBuilder, VarMap};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use safetensors::tensor::{Dtype, TensorView};
use safetensors::SafeTensors;

use crate::config::{fnv1a64, GimtpConfig};
use crate::error::{ModelError, Result};
use crate::model::Gimtp;
use crate::stats::FeatureStats;

/// Value of the `format` metadata key.
pub const FORMAT_NAME: &str = "lanecast-gimtp";
/// Value of the `format_version` metadata key written by this crate.
pub const FORMAT_VERSION: u32 = 1;
/// The bias of MLP_D2's output layer: rows 0-1 mu, 2-3 log-sigma, 4 rho (eq. 30).
const SIGMA_BIAS: &str = "decoder.mlp_d2.2.bias";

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
/// Each tensor draws from its own generator, seeded from `seed` and its name, so the values do
/// not depend on the order in which the layers ask for them.
fn seeded_values(seed: u64, name: &str, shape: &[usize]) -> Vec<f32> {
    let mut rng = StdRng::seed_from_u64(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ fnv1a64(name.as_bytes()));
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

fn candle_msg(m: String) -> candle_core::Error {
    candle_core::Error::Msg(m)
}

/// Creates every tensor the layers ask for with [`seeded_values`]; with a `VarMap`, as a
/// trainable `Var` registered in it.
struct SeededInit {
    seed: u64,
    varmap: Option<VarMap>,
}

impl SimpleBackend for SeededInit {
    fn get(&self, s: Shape, name: &str, _: Init, dtype: DType, dev: &Device) -> candle_core::Result<Tensor> {
        let t = Tensor::from_vec(seeded_values(self.seed, name, s.dims()), s, dev)?.to_dtype(dtype)?;
        let Some(varmap) = &self.varmap else { return Ok(t) };
        let var = Var::from_tensor(&t)?;
        let mut data = varmap.data().lock().map_err(|_| candle_msg("poisoned var map".into()))?;
        if data.insert(name.to_string(), var.clone()).is_some() {
            return Err(candle_msg(format!("the var map already holds `{name}`")));
        }
        Ok(var.as_tensor().clone())
    }

    fn get_unchecked(&self, name: &str, _: DType, _: &Device) -> candle_core::Result<Tensor> {
        Err(candle_msg(format!("seeded initialisation needs the shape of `{name}`")))
    }

    fn contains_tensor(&self, _: &str) -> bool {
        true
    }
}

/// The tensors of a weights file: each must be asked for with its exact shape.
struct StrictTensors(HashMap<String, Tensor>);

impl SimpleBackend for StrictTensors {
    fn get(&self, s: Shape, name: &str, _: Init, dtype: DType, dev: &Device) -> candle_core::Result<Tensor> {
        let t = self
            .0
            .get(name)
            .ok_or_else(|| candle_msg(format!("missing tensor `{name}` (expected shape {:?})", s.dims())))?;
        if t.shape() != &s {
            return Err(candle_msg(format!(
                "tensor `{name}` has shape {:?}, expected {:?}",
                t.dims(),
                s.dims()
            )));
        }
        t.to_dtype(dtype)?.to_device(dev)
    }

    fn get_unchecked(&self, name: &str, dtype: DType, dev: &Device) -> candle_core::Result<Tensor> {
        let t = self.0.get(name).ok_or_else(|| candle_msg(format!("missing tensor `{name}`")))?;
        t.to_dtype(dtype)?.to_device(dev)
    }

    fn contains_tensor(&self, name: &str) -> bool {
        self.0.contains_key(name)
    }
}

impl Gimtp {
    /// A model for inference initialised deterministically from `seed`: the same seed gives the
    /// same weights bit for bit.
    pub fn init_seeded(cfg: &GimtpConfig, seed: u64) -> Result<Self> {
        let vb =
            VarBuilder::from_backend(Box::new(SeededInit { seed, varmap: None }), DType::F32, Device::Cpu);
        Self::new(cfg, vb)
    }

    /// A trainable model with the weights of [`Gimtp::init_seeded`], every parameter a `Var`
    /// registered in the caller's (empty) `varmap`.
    pub fn init_trainable(cfg: &GimtpConfig, seed: u64, varmap: &VarMap) -> Result<Self> {
        let backend = SeededInit { seed, varmap: Some(varmap.clone()) };
        Self::new(cfg, VarBuilder::from_backend(Box::new(backend), DType::F32, Device::Cpu))
    }

    /// Loads a model for inference from the bytes of a weights file.
    pub fn from_safetensors_bytes(bytes: &[u8]) -> Result<Self> {
        Self::load(bytes, None)
    }

    /// Loads a model whose parameters become trainable `Var`s registered in the caller's
    /// (empty) `varmap` (to resume or fine-tune).
    pub fn from_safetensors_bytes_trainable(bytes: &[u8], varmap: &VarMap) -> Result<Self> {
        Self::load(bytes, Some(varmap))
    }

    /// Loads a model for inference from a weights file.
    pub fn from_file(path: impl AsRef<Path>) -> Result<Self> {
        Self::from_safetensors_bytes(&read_file(path.as_ref())?)
    }

    fn load(bytes: &[u8], varmap: Option<&VarMap>) -> Result<Self> {
        let meta = read_metadata(bytes)?;
        let st = SafeTensors::deserialize(bytes)
            .map_err(|e| ModelError::Weights(format!("not a safetensors file: {e}")))?;
        let model = Self::from_tensors(&meta.config, read_tensors(&st)?, varmap)?;
        Ok(model.with_feature_stats(meta.stats)?.with_provenance(meta.provenance))
    }

    /// A model from named tensors, strictly: every tensor `cfg` needs with its exact shape and
    /// no other. With a `VarMap`, every tensor becomes a trainable `Var` registered in it.
    pub fn from_tensors(
        cfg: &GimtpConfig,
        mut tensors: HashMap<String, Tensor>,
        varmap: Option<&VarMap>,
    ) -> Result<Self> {
        let file_names: Vec<String> = tensors.keys().cloned().collect();
        if let Some(varmap) = varmap {
            let mut data = varmap.data().lock().map_err(|_| ModelError::Config("poisoned var map".into()))?;
            for (name, t) in tensors.iter_mut() {
                let var = Var::from_tensor(t)?;
                *t = var.as_tensor().clone();
                data.insert(name.clone(), var);
            }
        }
        let vb = VarBuilder::from_backend(Box::new(StrictTensors(tensors)), DType::F32, Device::Cpu);
        let model = Self::new(cfg, vb).map_err(|e| match e {
            ModelError::Candle(e) => ModelError::Weights(e.to_string()),
            other => other,
        })?;
        let mut extra: Vec<&String> =
            file_names.iter().filter(|n| !model.named_parameters().iter().any(|(k, _)| k == *n)).collect();
        extra.sort();
        if let Some(first) = extra.first() {
            return werr(format!(
                "unexpected tensor `{first}` ({} unknown in total) for this config",
                extra.len()
            ));
        }
        Ok(model)
    }

    /// The same network with every predicted sigma multiplied by `scale` (a post-hoc
    /// temperature, e.g. fitted on validation data), folded into the weights: ln `scale` is
    /// added to the log-sigma outputs of MLP_D2 (`decoder.mlp_d2.2.bias` rows 2 and 3) and to
    /// both log-sigma clamps of the config, so exp(clamp(.)) scales exactly and the inference
    /// graph is unchanged (the fast engine reads the same file). The provenance records the
    /// accumulated factor as `sigma_scale`.
    pub fn with_sigma_scale(&self, scale: f32) -> Result<Self> {
        if !(scale.is_finite() && scale > 0.0) {
            return Err(ModelError::Config(format!("sigma scale must be a positive number, got {scale}")));
        }
        let shift = scale.ln();
        let mut cfg = self.config().clone();
        cfg.log_sigma_min += shift;
        cfg.log_sigma_max += shift;
        if !self.named_parameters().iter().any(|(n, _)| n == SIGMA_BIAS) {
            return werr(format!("no `{SIGMA_BIAS}` to fold a sigma scale into"));
        }
        let mut provenance = self.provenance().clone();
        let before: f32 = provenance.get("sigma_scale").and_then(|v| v.parse().ok()).unwrap_or(1.0);
        provenance.insert("sigma_scale".into(), (before * scale).to_string());
        let model = self.rebuilt(&cfg, |name, bias| {
            if name != SIGMA_BIAS {
                return Ok(bias);
            }
            let mut b: Vec<f32> = bias.to_vec1()?;
            b[2] += shift;
            b[3] += shift;
            Ok(Tensor::from_vec(b, 5, bias.device())?)
        })?;
        Ok(model.with_provenance(provenance))
    }

    /// The same network given the history roughness as one more input ([`crate::roughness`]),
    /// its weights zero: it predicts exactly what this one does until training moves them. The
    /// start of a fine-tuning run that adds the input.
    pub fn with_roughness_input(&self) -> Result<Self> {
        let mut cfg = self.config().clone();
        if cfg.roughness_input {
            return Err(ModelError::Config("the network reads the roughness already".into()));
        }
        cfg.roughness_input = true;
        let (c_in, s) = (self.config().in_features(), cfg.n_supports());
        self.rebuilt(&cfg, |name, theta| {
            if !name.ends_with("encoder.layers.0.theta.weight") {
                return Ok(theta);
            }
            // Columns are support-major (s * C_in + c): one zero column after each support's block.
            let c_out = theta.dim(0)?;
            let blocks = theta.reshape((c_out, s, c_in))?;
            let zero = Tensor::zeros((c_out, s, 1), DType::F32, theta.device())?;
            Ok(Tensor::cat(&[&blocks, &zero], 2)?.reshape((c_out, s * (c_in + 1)))?)
        })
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
            .map_err(|error| ModelError::Io { path: path.display().to_string(), error })
    }
}

/// The bytes of a weights file. Only a regular file is read: a FIFO or a device (`/dev/zero`)
/// would block a reload forever or fill the memory.
pub fn read_file(path: &Path) -> Result<Vec<u8>> {
    let io = |error| ModelError::Io { path: path.display().to_string(), error };
    let meta = std::fs::metadata(path).map_err(io)?;
    if !meta.is_file() {
        return Err(io(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            "not a regular file (a directory, FIFO or device)",
        )));
    }
    std::fs::read(path).map_err(io)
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

/// Every tensor of the file as f32 (the only dtype of the format); shapes are checked when the
/// layers ask for them, leftovers by [`Gimtp::load`].
fn read_tensors(st: &SafeTensors) -> Result<HashMap<String, Tensor>> {
    let mut out = HashMap::new();
    for (name, view) in st.tensors() {
        if view.dtype() != Dtype::F32 {
            return werr(format!("tensor `{name}` has dtype {:?}, expected F32", view.dtype()));
        }
        let data: Vec<f32> =
            view.data().chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
        // A NaN in a weight answers every request with NaN, or hides where a lone-car check
        // never looks (the future encoder), so a file with one is refused here.
        if let Some(k) = data.iter().position(|v| !v.is_finite()) {
            return werr(format!("tensor `{name}` holds {} at element {k}: weights must be finite", data[k]));
        }
        out.insert(name, Tensor::from_vec(data, view.shape().to_vec(), &Device::Cpu)?);
    }
    Ok(out)
}
