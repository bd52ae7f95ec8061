//! Weights file tests: seeded init, bit-exact round trip, strict validation on load.

mod common;

use std::collections::{BTreeMap, HashMap};

use common::{scenes, tiny, TestResult};
use lanecast_model::{force_single_thread, FeatureStats, Gimtp, ModelError};
use safetensors::tensor::TensorView;
use safetensors::SafeTensors;

fn bits(model: &Gimtp) -> Result<Vec<u32>, Box<dyn std::error::Error>> {
    let mut out = Vec::new();
    for (_, t) in model.named_parameters() {
        out.extend(t.flatten_all()?.to_vec1::<f32>()?.iter().map(|v| v.to_bits()));
    }
    Ok(out)
}

fn prediction_bits(model: &Gimtp) -> Result<Vec<u32>, Box<dyn std::error::Error>> {
    let (groups, _) = scenes(model.config(), 3);
    let mut out = Vec::new();
    for p in model.predict(&groups)? {
        for g in p.fused.iter().chain(p.modes.iter().flat_map(|m| m.trajectory.iter())) {
            out.extend([g.mu[0], g.mu[1], g.sigma[0], g.sigma[1], g.rho].iter().map(|v| v.to_bits()));
        }
        out.extend(p.lateral.iter().chain(&p.longitudinal).flatten().map(|v| v.to_bits()));
        out.extend(p.future_states.iter().flatten().flatten().map(|v| v.to_bits()));
    }
    Ok(out)
}

#[test]
fn seeded_init_is_deterministic() -> TestResult {
    let cfg = tiny();
    let a = bits(&Gimtp::init_seeded(&cfg, 42)?)?;
    assert_eq!(a, bits(&Gimtp::init_seeded(&cfg, 42)?)?);
    assert_ne!(a, bits(&Gimtp::init_seeded(&cfg, 43)?)?);
    Ok(())
}

#[test]
fn save_load_round_trip_is_bit_exact() -> TestResult {
    force_single_thread();
    let cfg = tiny();
    let (groups, _) = scenes(&cfg, 4);
    let model = Gimtp::init_seeded(&cfg, 9)?.with_feature_stats(FeatureStats::from_groups(&groups))?;
    let prov = BTreeMap::from([
        ("seed".to_string(), "9".to_string()),
        ("data".to_string(), "synthetic".to_string()),
    ]);
    let dir = std::env::temp_dir().join(format!("lanecast-model-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let path = dir.join("w.safetensors");
    model.save(&path, &prov)?;
    let loaded = Gimtp::from_file(&path)?;
    std::fs::remove_dir_all(&dir)?;
    assert_eq!(loaded.config(), model.config());
    assert_eq!(loaded.feature_stats(), model.feature_stats());
    assert_eq!(loaded.provenance().get("seed").map(String::as_str), Some("9"));
    assert_eq!(bits(&loaded)?, bits(&model)?);
    assert_eq!(prediction_bits(&loaded)?, prediction_bits(&model)?);
    let varmap = candle_nn::VarMap::new();
    let trainable = Gimtp::from_safetensors_bytes_trainable(&model.to_safetensors_bytes(&prov)?, &varmap)?;
    assert_eq!(varmap.all_vars().len(), model.named_parameters().len());
    assert_eq!(prediction_bits(&trainable.detached()?)?, prediction_bits(&model)?);
    // A trainable model and an inference model built from the same seed agree.
    let trained = Gimtp::init_trainable(&cfg, 9, &candle_nn::VarMap::new())?
        .with_feature_stats(model.feature_stats().clone())?;
    assert_eq!(bits(&trained)?, bits(&model)?);
    Ok(())
}

/// Re-serialises `bytes` with `edit` applied to the tensor map and metadata.
fn rewrite(
    bytes: &[u8],
    edit: impl FnOnce(&mut Vec<(String, Vec<usize>, Vec<u8>)>, &mut HashMap<String, String>),
) -> Result<Vec<u8>, Box<dyn std::error::Error>> {
    let st = SafeTensors::deserialize(bytes)?;
    let (_, meta) = SafeTensors::read_metadata(bytes)?;
    let mut md = meta.metadata().clone().unwrap_or_default();
    let mut tensors: Vec<_> =
        st.tensors().into_iter().map(|(n, v)| (n, v.shape().to_vec(), v.data().to_vec())).collect();
    edit(&mut tensors, &mut md);
    let mut views = Vec::new();
    for (n, s, d) in &tensors {
        views.push((n.clone(), TensorView::new(safetensors::Dtype::F32, s.clone(), d)?));
    }
    Ok(safetensors::tensor::serialize(views, Some(md))?)
}

fn weights_error(bytes: &[u8]) -> String {
    match Gimtp::from_safetensors_bytes(bytes) {
        Err(ModelError::Weights(m)) => m,
        Err(e) => format!("other error: {e}"),
        Ok(_) => "loaded".to_string(),
    }
}

#[test]
fn load_rejects_mismatches_by_name() -> TestResult {
    let model = Gimtp::init_seeded(&tiny(), 1)?;
    let good = model.to_safetensors_bytes(&BTreeMap::new())?;
    let name = "decoder.mlp_d1.weight";

    let wrong_shape = rewrite(&good, |ts, _| {
        if let Some(t) = ts.iter_mut().find(|t| t.0 == name) {
            t.1 = vec![t.1[0] * 2, t.1[1] / 2];
        }
    })?;
    let m = weights_error(&wrong_shape);
    assert!(m.contains(name) && m.contains("expected"), "{m}");

    let missing = rewrite(&good, |ts, _| ts.retain(|t| t.0 != name))?;
    let m = weights_error(&missing);
    assert!(m.contains("missing tensor") && m.contains(name), "{m}");

    let extra = rewrite(&good, |ts, _| ts.push(("junk.weight".into(), vec![1], vec![0; 4])))?;
    let m = weights_error(&extra);
    assert!(m.contains("junk.weight"), "{m}");

    let bad_config = rewrite(&good, |_, md| {
        md.insert("config".into(), "{not json".into());
    })?;
    assert!(weights_error(&bad_config).contains("config"));

    let no_stats = rewrite(&good, |_, md| {
        md.remove("feature_stats");
    })?;
    assert!(weights_error(&no_stats).contains("feature_stats"));

    let future = rewrite(&good, |_, md| {
        md.insert("format_version".into(), "99".into());
    })?;
    assert!(weights_error(&future).contains("format_version"));

    assert!(weights_error(b"garbage").contains("safetensors"));

    let future_encoder = "future_encoder.time_map.weight";
    for bad in [f32::NAN, f32::INFINITY] {
        let poisoned = rewrite(&good, |ts, _| {
            if let Some(t) = ts.iter_mut().find(|t| t.0 == future_encoder) {
                t.2[12..16].copy_from_slice(&bad.to_le_bytes());
            }
        })?;
        let m = weights_error(&poisoned);
        assert!(m.contains(future_encoder) && m.contains("at element 3: weights must be finite"), "{m}");
    }
    Ok(())
}

/// A sigma scale folded into the weights multiplies every predicted sigma (fused and modes),
/// survives a save and load, and leaves everything else as it was.
#[test]
fn sigma_scale_multiplies_sigmas_only() -> TestResult {
    force_single_thread();
    let model = Gimtp::init_seeded(&tiny(), 7)?;
    let scaled = model.with_sigma_scale(2.5)?.with_sigma_scale(2.0)?;
    assert_eq!(scaled.provenance().get("sigma_scale").map(String::as_str), Some("5"));
    let back = Gimtp::from_safetensors_bytes(&scaled.to_safetensors_bytes(&BTreeMap::new())?)?;
    let (groups, _) = scenes(model.config(), 3);
    for (a, b) in model.predict(&groups)?.iter().zip(back.predict(&groups)?) {
        assert_eq!(a.lateral, b.lateral);
        let gaussians = |p: &lanecast_model::GroupPrediction| -> Vec<lanecast_model::Gaussian2> {
            p.fused.iter().chain(p.modes.iter().flat_map(|m| m.trajectory.iter())).copied().collect()
        };
        for (g, h) in gaussians(a).iter().zip(gaussians(&b)) {
            assert_eq!((g.mu, g.rho), (h.mu, h.rho));
            for k in 0..2 {
                assert!((h.sigma[k] / g.sigma[k] - 5.0).abs() < 1e-4, "{} -> {}", g.sigma[k], h.sigma[k]);
            }
        }
    }
    let err = model.with_sigma_scale(0.0).expect_err("zero");
    assert!(err.to_string().contains("positive"), "{err}");
    Ok(())
}

/// Widening by the roughness input adds zero weights: the predictions stay, the file round
/// trips with the input, and configs without it serialise (and hash) as before it existed.
#[test]
fn roughness_input_starts_at_zero_and_round_trips() -> TestResult {
    force_single_thread();
    let (groups, _) = scenes(&tiny(), 3);
    let model = Gimtp::init_seeded(&tiny(), 7)?.with_feature_stats(FeatureStats::from_groups(&groups))?;
    assert!(!model.config().to_json().contains("roughness"), "{}", model.config().to_json());
    let widened = model.with_roughness_input()?;
    assert!(widened.config().roughness_input);
    assert_eq!(widened.parameter_count(), model.parameter_count() + 2 * 4 * tiny().dgcn_hidden);
    for (a, b) in model.predict(&groups)?.iter().zip(widened.predict(&groups)?) {
        for (g, h) in a.fused.iter().zip(&b.fused) {
            for k in 0..2 {
                assert!((g.mu[k] - h.mu[k]).abs() < 1e-5 && (g.sigma[k] - h.sigma[k]).abs() < 1e-5);
            }
        }
        assert_eq!(a.interaction_history, b.interaction_history);
    }
    let back = Gimtp::from_safetensors_bytes(&widened.to_safetensors_bytes(&BTreeMap::new())?)?;
    assert_eq!(back.config(), widened.config());
    assert_eq!(prediction_bits(&back)?, prediction_bits(&widened)?);
    let err = widened.with_roughness_input().expect_err("twice");
    assert!(err.to_string().contains("already"), "{err}");
    Ok(())
}
