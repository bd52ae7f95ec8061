//! Hot reload under load: a real `lanecastd` serves three client threads continuously while its
//! weights file is replaced and reloaded 10 times (by SIGHUP and by `request_reload`, which
//! `lanecast reload` wraps), alternating two weight files and a corrupt one. Every request is
//! answered `Ok`, and every answer's model version is that of weights live while it was in
//! flight; the corrupt file is refused and reported, the old model serving on. Start-up refuses
//! what a reload refuses (weights that fail the self-check, a bad config value), by name.
#![allow(clippy::unwrap_used)]

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use candle_nn::VarMap;
use common::{predict_eventually, sample_group, unique_service, Daemon};
use lanecast_client::{read_status, request_reload, ReloadOutcome};
use lanecast_model::config::fnv1a64;
use lanecast_model::Gimtp;
use lanecast_schema::Status;
use lanecastd::engine::EngineOptions;
use lanecastd::reload::{load, ReloadSpec};

const CLIENTS: usize = 3;
const RELOADS: usize = 10;
const OUTCOME_TIMEOUT: Duration = Duration::from_secs(60);

/// The shipped weights with every parameter scaled by 1.02: another valid model of the same
/// architecture, made here instead of shipped.
fn perturbed(bytes: &[u8]) -> Vec<u8> {
    let varmap = VarMap::new();
    let model = Gimtp::from_safetensors_bytes_trainable(bytes, &varmap).unwrap();
    {
        let vars = varmap.data().lock().unwrap();
        for var in vars.values() {
            var.set(&var.affine(1.02, 0.0).unwrap()).unwrap();
        }
    }
    let provenance = BTreeMap::from([("note".to_string(), "reload test: scaled by 1.02".to_string())]);
    model.to_safetensors_bytes(&provenance).unwrap()
}

/// Every parameter mapped by `x -> a x + b`.
fn affine(bytes: &[u8], a: f64, b: f64) -> Vec<u8> {
    let varmap = VarMap::new();
    let model = Gimtp::from_safetensors_bytes_trainable(bytes, &varmap).unwrap();
    {
        let vars = varmap.data().lock().unwrap();
        for var in vars.values() {
            var.set(&var.affine(a, b).unwrap()).unwrap();
        }
    }
    model.to_safetensors_bytes(&BTreeMap::new()).unwrap()
}

/// A reload's validation, in process: good weights load; NaN weights are refused by the
/// loader; finite weights that answer infinities fail the self-check forward pass; a missing
/// file is named.
#[test]
fn validation_refuses_weights_that_answer_nan() {
    let dir = std::env::temp_dir().join(unique_service("reload-validate"));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("w.safetensors");
    let serving = lanecastd::Engine::load(None).unwrap();
    let spec = ReloadSpec {
        weights: Some(path.clone()),
        options: EngineOptions::default(),
        limits: serving.limits(),
    };
    install(&path, &perturbed(lanecast_weights::DEFAULT_SAFETENSORS));
    assert!(load(&spec).is_ok());
    install(&path, &affine(lanecast_weights::DEFAULT_SAFETENSORS, 0.0, f64::NAN));
    let e = format!("{:#}", load(&spec).unwrap_err());
    assert!(e.contains("weights must be finite"), "{e}");
    install(&path, &affine(lanecast_weights::DEFAULT_SAFETENSORS, 1e30, 0.0));
    let e = format!("{:#}", load(&spec).unwrap_err());
    assert!(e.contains("self-check forward pass gave non-finite"), "{e}");
    std::fs::remove_file(&path).unwrap();
    let e = format!("{:#}", load(&spec).unwrap_err());
    assert!(e.contains("w.safetensors"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A weights path that is a FIFO or a device is refused at once: reading one blocked the reload
/// thread for good (every later reload and the shutdown waited on it), or filled the memory.
#[test]
fn weights_that_are_no_regular_file_are_refused() {
    let dir = std::env::temp_dir().join(unique_service("reload-fifo"));
    std::fs::create_dir_all(&dir).unwrap();
    let fifo = dir.join("w.safetensors");
    assert!(Command::new("mkfifo").arg(&fifo).status().unwrap().success());
    let limits = lanecastd::Engine::load(None).unwrap().limits();
    for path in [fifo, PathBuf::from("/dev/zero"), dir.clone()] {
        let spec = ReloadSpec { weights: Some(path.clone()), options: EngineOptions::default(), limits };
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || tx.send(load(&spec).map(|_| ()).map_err(|e| format!("{e:#}"))));
        let result = rx.recv_timeout(Duration::from_secs(30)).expect("the load blocked");
        let e = result.expect_err("loaded weights from no regular file");
        assert!(e.contains("not a regular file") && e.contains(&path.display().to_string()), "{e}");
    }
    let out = Command::new(env!("CARGO_BIN_EXE_lanecastd")).args(["--config", "/dev/zero"]).output();
    let e = String::from_utf8_lossy(&out.unwrap().stderr).to_string();
    assert!(e.contains("/dev/zero") && e.contains("not a regular file"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Replaces the weights file at once (a reload never reads a half-written file).
fn install(path: &Path, bytes: &[u8]) {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, bytes).unwrap();
    std::fs::rename(&tmp, path).unwrap();
}

/// One answered request: when it was sent and answered, and the model version of each group.
struct Answer {
    sent: Instant,
    received: Instant,
    versions: Vec<u64>,
    first_mu: f32,
}

/// A model that served from `from` (when its reload was requested; the start for the first)
/// until `to` (when the next swap was confirmed; open for the last).
struct Epoch {
    version: u64,
    from: Instant,
    to: Option<Instant>,
}

#[test]
fn reloads_under_load_answer_every_request_with_a_live_model() {
    let dir = std::env::temp_dir().join(unique_service("reload-weights"));
    std::fs::create_dir_all(&dir).unwrap();
    let weights = dir.join("live.safetensors");
    let a = lanecast_weights::DEFAULT_SAFETENSORS.to_vec();
    let b = perturbed(&a);
    let corrupt = a[..a.len() / 2].to_vec();
    let (va, vb) = (fnv1a64(&a), fnv1a64(&b));
    assert_ne!(va, vb);
    install(&weights, &a);

    let start = Instant::now();
    let daemon = Daemon::spawn(
        &unique_service("reload"),
        &["--weights", weights.to_str().unwrap(), "--max-queue-delay-ms", "0"],
    );
    let stop = Arc::new(AtomicBool::new(false));
    let clients: Vec<_> = (0..CLIENTS)
        .map(|c| {
            let (stop, config) = (stop.clone(), daemon.client_config());
            std::thread::spawn(move || {
                let mut client = lanecast_client::Client::connect(config).unwrap();
                let groups: Vec<_> = (0..1 + c).map(|i| sample_group(7, c as u64, i as u64)).collect();
                predict_eventually(&mut client, &groups);
                let mut answers = Vec::new();
                while !stop.load(Ordering::Relaxed) {
                    let sent = Instant::now();
                    let view = client.predict(&groups, Duration::from_secs(30)).unwrap_or_else(|e| {
                        panic!("client {c}: request {} not answered: {e}", answers.len())
                    });
                    let received = Instant::now();
                    for p in view.iter() {
                        assert_eq!(
                            p.status(),
                            Some(Status::Ok),
                            "client {c}: {}",
                            lanecast_client::status_text(p)
                        );
                    }
                    let versions = view.iter().map(|p| p.model_version).collect();
                    answers.push(Answer { sent, received, versions, first_mu: view[0].fused[5].mu[0] });
                }
                answers
            })
        })
        .collect();

    let mut epochs = vec![Epoch { version: va, from: start, to: None }];
    let (mut swapped, mut refused) = (0, 0);
    for i in 0..RELOADS {
        std::thread::sleep(Duration::from_millis(300));
        let (bytes, version) = match i % 3 {
            0 => (&b, Some(vb)),
            1 => (&corrupt, None),
            _ => (&a, Some(va)),
        };
        install(&weights, bytes);
        let requested = Instant::now();
        let outcome = if i % 2 == 0 {
            request_reload(&daemon.service, None, OUTCOME_TIMEOUT).unwrap()
        } else {
            sighup_and_wait(&daemon, swapped, refused)
        };
        let confirmed = Instant::now();
        let status = read_status(&daemon.service, Duration::from_secs(10)).unwrap();
        match (version, outcome) {
            (Some(v), ReloadOutcome::Swapped { model_version }) => {
                assert_eq!(model_version, v, "reload {i}");
                assert_eq!(status.model_version, v);
                assert!(status.last_reload_error.is_empty(), "{:?}", status.last_reload_error);
                epochs.last_mut().unwrap().to = Some(confirmed);
                epochs.push(Epoch { version: v, from: requested, to: None });
                swapped += 1;
            }
            (None, ReloadOutcome::Failed { reason }) => {
                assert!(reason.contains("live.safetensors"), "the reason names the file: {reason}");
                assert_eq!(status.model_version, epochs.last().unwrap().version, "the old model serves on");
                assert_eq!(status.last_reload_error.text(), reason);
                refused += 1;
            }
            (want, got) => panic!("reload {i}: wanted version {want:?}, got {got:?}"),
        }
    }
    std::thread::sleep(Duration::from_millis(300));
    stop.store(true, Ordering::Relaxed);
    let answers: Vec<Vec<Answer>> = clients.into_iter().map(|t| t.join().unwrap()).collect();

    let status = read_status(&daemon.service, Duration::from_secs(10)).unwrap();
    assert_eq!((status.reloads, status.reload_failures), (swapped, refused));
    assert_eq!((swapped, refused), (7, 3));
    assert_eq!(status.responses_lost, 0);
    let live_at = |v: u64, a: &Answer| {
        epochs.iter().any(|e| e.version == v && e.from <= a.received && e.to.is_none_or(|to| a.sent <= to))
    };
    let mut mu_by_version = BTreeMap::new();
    for (c, answers) in answers.iter().enumerate() {
        assert!(answers.len() > RELOADS, "client {c} made only {} requests", answers.len());
        for (k, a) in answers.iter().enumerate() {
            for &v in &a.versions {
                assert!(live_at(v, a), "client {c} request {k}: model {v:016x} was not live while in flight");
            }
            mu_by_version.entry((c, a.versions[0])).or_insert(a.first_mu);
        }
    }
    for c in 0..CLIENTS {
        let (ma, mb) = (mu_by_version.get(&(c, va)), mu_by_version.get(&(c, vb)));
        assert!(ma.is_some() && mb.is_some(), "client {c} was answered by both models");
        assert_ne!(ma, mb, "client {c}: the two models answer differently");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// SIGHUP, then the outcome from the reload counters (what `request_reload` does after notifying).
fn sighup_and_wait(daemon: &Daemon, swapped: u64, refused: u64) -> ReloadOutcome {
    let pid = daemon.child.id().to_string();
    assert!(Command::new("kill").args(["-HUP", &pid]).status().unwrap().success());
    let start = Instant::now();
    loop {
        let s = read_status(&daemon.service, Duration::from_secs(10)).unwrap();
        if s.reload_failures > refused {
            return ReloadOutcome::Failed { reason: s.last_reload_error.text().into_owned() };
        }
        if s.reloads > swapped {
            return ReloadOutcome::Swapped { model_version: s.model_version };
        }
        assert!(start.elapsed() < OUTCOME_TIMEOUT, "no reload outcome after SIGHUP");
    }
}

/// At start the daemon refuses what a reload refuses, naming the file: it once served weights
/// that failed the self-check (every request answered internal, the probe saying ready).
#[test]
fn start_refuses_weights_that_fail_the_self_check() {
    let dir = std::env::temp_dir().join(unique_service("start-refuses"));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("blown.safetensors");
    install(&path, &affine(lanecast_weights::DEFAULT_SAFETENSORS, 1e30, 0.0));
    let run = |weights: &Path| {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_lanecastd"))
            .args(["--service", &unique_service("start-refuses")])
            .arg("--weights")
            .arg(weights)
            .env("RUST_LOG", "warn")
            .output()
            .unwrap();
        assert!(!out.status.success(), "lanecastd served {}", weights.display());
        String::from_utf8_lossy(&out.stderr).to_string()
    };
    let e = run(&path);
    assert!(e.contains("self-check") && e.contains("blown.safetensors"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A value the daemon cannot run with, from a config file, names the file.
#[test]
fn a_bad_value_in_the_config_file_names_the_file() {
    let dir = std::env::temp_dir().join(unique_service("bad-config"));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("c.toml");
    std::fs::write(&path, "max_batch = 0\n").unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_lanecastd"))
        .arg("--config")
        .arg(&path)
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && e.contains("c.toml") && e.contains("max_batch must be at least 1"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
