//! Short real training runs on a simulated recording: both loss stages, checkpoints, the log,
//! and resumes that continue exactly, keep the best score and refuse what they cannot honour.
#![allow(clippy::unwrap_used)]

use std::ops::ControlFlow;
use std::path::PathBuf;
use std::sync::OnceLock;

use lanecast_data::{Sample, Split};
use lanecast_model::{force_single_thread, Gimtp, GimtpConfig, LossConfig};
use lanecast_train::calibrate::{fit_sigma_scale, Objective};
use lanecast_train::checkpoint::{read_state, state_bytes, write_atomic, Best};
use lanecast_train::trainer::files;
use lanecast_train::{evaluate, train, TrainError, TrainEvent, TrainOptions, TrainSummary};

mod common;
use common::{scratch, simulated_minute};

/// (train, val) from one simulated minute, made once for all tests of this file.
fn data() -> &'static (Vec<Sample>, Vec<Sample>) {
    static DATA: OnceLock<(Vec<Sample>, Vec<Sample>)> = OnceLock::new();
    DATA.get_or_init(|| {
        let dir = scratch("data");
        let samples = simulated_minute(&dir);
        let _ = std::fs::remove_dir_all(&dir);
        let (val, train_set): (Vec<_>, Vec<_>) =
            samples.into_iter().take(96).partition(|s| s.split != Split::Train);
        assert!(train_set.len() >= 16 && !val.is_empty(), "{} train, {} val", train_set.len(), val.len());
        (train_set, val)
    })
}

fn quiet(_: TrainEvent) -> ControlFlow<()> {
    ControlFlow::Continue(())
}

fn run(opts: &TrainOptions) -> Result<TrainSummary, TrainError> {
    force_single_thread();
    let (train_set, val) = data();
    train(&GimtpConfig::small(), train_set, val, opts, &mut quiet)
}

fn options(out_dir: PathBuf, epochs: usize) -> TrainOptions {
    TrainOptions {
        epochs,
        batch_size: 16,
        loss: LossConfig { mse_warmup_epochs: 1, ..LossConfig::default() },
        out_dir,
        ..Default::default()
    }
}

fn param_bits(path: &std::path::Path) -> Vec<u32> {
    param_bits_of(&Gimtp::from_file(path).expect("weights load"))
}

fn param_bits_of(m: &Gimtp) -> Vec<u32> {
    m.named_parameters()
        .iter()
        .flat_map(|(_, t)| t.flatten_all().unwrap().to_vec1::<f32>().unwrap())
        .map(f32::to_bits)
        .collect()
}

#[test]
fn trains_both_stages_and_resumes() {
    let dir = scratch("smoke");
    let opts = options(dir.join("run"), 2);
    let summary = run(&opts).expect("train");
    assert_eq!(summary.epochs.iter().map(|e| e.stage).collect::<Vec<_>>(), ["mse", "nll"]);
    assert!(summary.epochs.iter().all(|e| e.train_loss.is_finite()));
    assert_eq!(summary.best.map(|b| b.epoch), Some(1), "an NLL-stage epoch beats every MSE-stage one");

    let best = Gimtp::from_file(&summary.best_path).expect("best checkpoint loads");
    assert_eq!(best.provenance().get("seed").map(String::as_str), Some("1"));
    let report = evaluate(&best, &data().1, 32).expect("evaluate");
    assert_eq!(report.samples, data().1.len() as u64);
    assert!(report.rmse_fused.iter().all(|r| r.is_finite()));

    // The sigma temperature: its closed-form NLL is what the calibrated weights then score.
    let cover = fit_sigma_scale(&best, &data().1, 32, Objective::Coverage).expect("fit");
    assert!((cover.coverage_1sigma_after - 0.3935).abs() < 0.02, "{cover:?}");
    let fit = fit_sigma_scale(&best, &data().1, 32, Objective::Nll).expect("fit");
    assert!(fit.nll_after <= fit.nll_before + 1e-9, "{fit:?}");
    assert!(
        (fit.nll_before - report.nll).abs() < 1e-3 * report.nll.abs().max(1.0),
        "{fit:?} vs {}",
        report.nll
    );
    let calibrated =
        evaluate(&best.with_sigma_scale(fit.scale as f32).expect("scale"), &data().1, 32).expect("eval");
    assert!(
        (calibrated.nll - fit.nll_after).abs() < 1e-3 * fit.nll_after.abs().max(1.0),
        "{fit:?} vs {}",
        calibrated.nll
    );
    assert_eq!(calibrated.rmse_fused, report.rmse_fused, "only the sigmas change");
    assert!((calibrated.coverage_1sigma - fit.coverage_1sigma_after).abs() < 1e-3, "{fit:?}");

    let resumed = run(&TrainOptions { epochs: 3, resume: true, ..opts.clone() }).expect("resume");
    assert_eq!(resumed.epochs.iter().map(|e| e.epoch).collect::<Vec<_>>(), [2]);
    let log = std::fs::read_to_string(opts.out_dir.join(files::LOG)).expect("log");
    assert_eq!(log.lines().count(), 1 + 3, "header and one row per epoch:\n{log}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Two epochs in one go and one epoch plus a resume give the same weights bit for bit: the
/// resume point carries the parameters, Adam's moments, its step count and the learning rate.
#[test]
fn optimiser_state_round_trip_makes_a_resume_exact() {
    let dir = scratch("exact");
    let straight = options(dir.join("straight"), 2);
    run(&straight).expect("straight run");
    let split = options(dir.join("split"), 1);
    run(&split).expect("first half");
    let state = read_state(&split.out_dir.join(files::STATE)).expect("state");
    assert_eq!(state.state.epochs_done, 1);
    assert!(state.state.optimiser_steps > 0);
    let (lr, decay) = (split.learning_rate, split.lr_decay);
    assert!((state.state.learning_rate - lr * decay).abs() < 1e-12, "the schedule moved on");
    assert_eq!(state.moments.len(), 2 * state.params.len(), "first and second moment per parameter");
    assert!(state
        .moments
        .values()
        .any(|m| m.abs().unwrap().sum_all().unwrap().to_scalar::<f32>().unwrap() > 0.0));
    run(&TrainOptions { epochs: 2, resume: true, ..split.clone() }).expect("second half");
    let (a, b) =
        (param_bits(&straight.out_dir.join(files::LAST)), param_bits(&split.out_dir.join(files::LAST)));
    assert_eq!(a.len(), b.len());
    assert!(a == b, "a resumed run must continue exactly");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A restart keeps the best score of the run so far and never replaces best.safetensors with
/// a worse epoch.
#[test]
fn resume_keeps_best() {
    let dir = scratch("best");
    let opts = TrainOptions {
        loss: LossConfig { mse_warmup_epochs: 0, ..LossConfig::default() },
        ..options(dir.join("run"), 1)
    };
    run(&opts).expect("first run");
    // Pretend the finished epoch scored far better than any later one can.
    let state_path = opts.out_dir.join(files::STATE);
    let mut loaded = read_state(&state_path).expect("state");
    let record = Best { epoch: 0, nll_stage: true, val_rmse_fused_mean: 1e-6 };
    loaded.state.best = Some(record);
    let params: Vec<_> = {
        let mut p: Vec<_> = loaded.params.into_iter().collect();
        p.sort_by(|a, b| a.0.cmp(&b.0));
        p
    };
    let moments: Vec<_> = loaded.moments.into_iter().collect();
    let bytes = state_bytes(&loaded.state, &params, &moments, &loaded.stats, &loaded.provenance)
        .expect("state bytes");
    write_atomic(&state_path, &bytes).expect("write state");
    let best_before = std::fs::read(opts.out_dir.join(files::BEST)).expect("best");

    let resumed = run(&TrainOptions { epochs: 3, resume: true, ..opts.clone() }).expect("resume");
    assert_eq!(resumed.epochs.len(), 2);
    assert!(resumed.epochs.iter().all(|e| !e.best), "no later epoch beats the restored best");
    assert_eq!(resumed.best, Some(record));
    assert_eq!(
        std::fs::read(opts.out_dir.join(files::BEST)).expect("best"),
        best_before,
        "best.safetensors untouched"
    );
    assert_eq!(read_state(&state_path).expect("state").state.best, Some(record));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn resume_refuses_what_it_cannot_honour() {
    let dir = scratch("refuse");
    let opts = options(dir.join("run"), 1);
    let nothing = run(&TrainOptions { resume: true, ..opts.clone() }).expect_err("nothing to resume");
    assert!(nothing.to_string().contains("nothing to resume"), "{nothing}");

    run(&opts).expect("train");
    let again = run(&opts).expect_err("a fresh run over an existing one");
    assert!(again.to_string().contains("--resume"), "{again}");

    let batch =
        run(&TrainOptions { resume: true, epochs: 2, batch_size: 8, ..opts.clone() }).expect_err("batch");
    assert!(batch.to_string().contains("`batch_size` is 16 in the checkpoint and 8 now"), "{batch}");
    let alpha = run(&TrainOptions {
        resume: true,
        epochs: 2,
        loss: LossConfig { alpha: 0.5, ..opts.loss.clone() },
        ..opts.clone()
    })
    .expect_err("alpha");
    assert!(alpha.to_string().contains("`loss.alpha`"), "{alpha}");
    let (train_set, val) = data();
    let wider = GimtpConfig { dgcn_hidden: 48, ..GimtpConfig::small() };
    let cfg =
        train(&wider, train_set, val, &TrainOptions { resume: true, epochs: 2, ..opts.clone() }, &mut quiet)
            .expect_err("config");
    assert!(cfg.to_string().contains("`config.dgcn_hidden` is 32 in the checkpoint and 48 now"), "{cfg}");
    let fewer = train(
        &GimtpConfig::small(),
        &train_set[1..],
        val,
        &TrainOptions { resume: true, epochs: 2, ..opts },
        &mut quiet,
    )
    .expect_err("data");
    assert!(fewer.to_string().contains("`data_count` is"), "{fewer}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// `init` starts from a weights file: at a zero learning rate the saved weights are the file's
/// bit for bit, with its feature statistics (not those of the new data) and its calibrated
/// log-sigma clamps; another network is refused with the differing field, and a resume must
/// name the same file.
#[test]
fn fine_tuning_starts_from_the_init_weights() {
    force_single_thread();
    let dir = scratch("init");
    let base = options(dir.join("base"), 1);
    run(&base).expect("base run");
    let best = Gimtp::from_file(base.out_dir.join(files::BEST)).expect("best");
    let calibrated = best.with_sigma_scale(1.3).expect("scale");
    let file = dir.join("calibrated.safetensors");
    std::fs::write(&file, calibrated.to_safetensors_bytes(&Default::default()).expect("bytes"))
        .expect("write");

    let (train_set, val) = data();
    let half = &train_set[..train_set.len() / 2];
    let still =
        TrainOptions { init: Some(file.clone()), learning_rate: 0.0, ..options(dir.join("still"), 1) };
    train(&GimtpConfig::small(), half, val, &still, &mut quiet).expect("fine-tune");
    let last = still.out_dir.join(files::LAST);
    assert!(param_bits(&file) == param_bits(&last), "a zero learning rate keeps the init weights");
    let tuned = Gimtp::from_file(&last).expect("last");
    assert_eq!(tuned.feature_stats(), calibrated.feature_stats());
    assert_eq!(tuned.config(), calibrated.config());
    assert!(tuned.provenance()["init"].contains("calibrated.safetensors"), "{:?}", tuned.provenance());

    let wider = GimtpConfig { mlp_v: 128, ..GimtpConfig::small() };
    let other = TrainOptions { init: Some(file.clone()), ..options(dir.join("wider"), 1) };
    let err = train(&wider, half, val, &other, &mut quiet).expect_err("another network");
    assert!(err.to_string().contains("`mlp_v` is 64 in the file and 128 now"), "{err}");

    // Asking for the roughness input widens the file's network by it, with zero weights; a
    // file that has it is refused by a run that does not ask for it.
    let rough = GimtpConfig { roughness_input: true, ..GimtpConfig::small() };
    let widened =
        TrainOptions { init: Some(file.clone()), learning_rate: 0.0, ..options(dir.join("rough"), 1) };
    train(&rough, half, val, &widened, &mut quiet).expect("fine-tune with the roughness input");
    let tuned = Gimtp::from_file(widened.out_dir.join(files::LAST)).expect("last");
    assert_eq!(tuned.config(), &GimtpConfig { roughness_input: true, ..calibrated.config().clone() });
    assert_eq!(
        param_bits(&widened.out_dir.join(files::LAST)),
        param_bits_of(&calibrated.with_roughness_input().expect("widen"))
    );
    let back =
        TrainOptions { init: Some(widened.out_dir.join(files::LAST)), ..options(dir.join("unrough"), 1) };
    let err = train(&GimtpConfig::small(), half, val, &back, &mut quiet).expect_err("a roughness file");
    assert!(err.to_string().contains("reads the roughness input"), "{err}");

    // The same network in another file (its provenance differs): a resume must not switch.
    let copy = dir.join("copy.safetensors");
    let note = [("note".to_string(), "copy".to_string())].into();
    std::fs::write(&copy, calibrated.to_safetensors_bytes(&note).expect("bytes")).expect("write");
    let swapped = TrainOptions { init: Some(copy), resume: true, epochs: 2, ..still.clone() };
    let err = train(&GimtpConfig::small(), half, val, &swapped, &mut quiet).expect_err("another init file");
    assert!(err.to_string().contains("`init` is"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// An observer that stops the run mid-epoch leaves the last finished epoch on disk.
#[test]
fn an_interrupted_epoch_leaves_the_last_finished_one() {
    force_single_thread();
    let dir = scratch("interrupt");
    let opts = options(dir.join("run"), 3);
    let (train_set, val) = data();
    let mut stop_in_epoch_1 = |e: TrainEvent| {
        if matches!(e, TrainEvent::Batch { epoch: 1, .. }) {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    };
    let summary = train(&GimtpConfig::small(), train_set, val, &opts, &mut stop_in_epoch_1).expect("train");
    assert_eq!(summary.interrupted, Some(1));
    assert_eq!(summary.epochs_done, 1);
    assert_eq!(read_state(&opts.out_dir.join(files::STATE)).expect("state").state.epochs_done, 1);
    let resumed = run(&TrainOptions { resume: true, ..opts }).expect("resume");
    assert_eq!(resumed.epochs.iter().map(|e| e.epoch).collect::<Vec<_>>(), [1, 2]);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A checkpoint goes through a temporary file and a rename: a write that cannot complete
/// leaves the previous file as it was, and a completed one leaves no temporary behind.
#[test]
fn atomic_checkpoint() {
    let dir = scratch("atomic");
    let path = dir.join("w.safetensors");
    write_atomic(&path, b"first").expect("write");
    write_atomic(&path, b"second").expect("overwrite");
    assert_eq!(std::fs::read(&path).expect("read"), b"second");
    assert!(!dir.join("w.safetensors.tmp").exists());
    // Block the temporary name: the write fails and the old content survives.
    std::fs::create_dir_all(dir.join("w.safetensors.tmp")).expect("blocker");
    let err = write_atomic(&path, b"third").expect_err("blocked");
    assert!(err.to_string().contains("w.safetensors.tmp"), "{err}");
    assert_eq!(std::fs::read(&path).expect("read"), b"second");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Lateral class weights train a tilted classifier; what is saved has the tilt taken back out
/// (its LatMLP bias is the trained one plus -ln w), while the resume state keeps the trained one.
#[test]
fn class_weights_are_taken_back_out_of_the_saved_classifier() {
    let dir = scratch("lateral-weights");
    let w = [1.0f32, 4.0, 2.0];
    let opts = TrainOptions {
        loss: LossConfig { mse_warmup_epochs: 1, lateral_weights: w, ..LossConfig::default() },
        ..options(dir.clone(), 1)
    };
    run(&opts).expect("train");
    let bias = |file: &str, key: &str| -> Vec<f32> {
        let t = candle_core::safetensors::load(dir.join(file), &candle_core::Device::Cpu).expect(file);
        t[key].to_vec1::<f32>().expect("bias")
    };
    let trained = bias(files::STATE, "param.intention.lat_mlp.2.bias");
    let saved = bias(files::LAST, "intention.lat_mlp.2.bias");
    for ((t, s), w) in trained.iter().zip(&saved).zip(w) {
        assert!((s - (t - w.ln())).abs() < 1e-6, "saved {s}, trained {t}, weight {w}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
