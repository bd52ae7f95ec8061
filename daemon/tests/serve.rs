//! Multi-process tests: a real `lanecastd` child process, real iceoryx2 shared memory.
//! Every test uses its own service name, so they run in parallel. No test asserts a
//! wall-clock duration. `LANECAST_SOAK=1` makes the parallel-clients test 5x longer. Kill -9,
//! overload, hostile-input and soak suites are in the system tests (`tests/`).
#![allow(clippy::unwrap_used)]

mod common;

use std::io::Read;
use std::process::{Command, Stdio};
use std::time::Duration;

use common::{predict_eventually, sample_group, unique_service, Daemon, Rng};
use lanecast_client::{read_status, Client, ClientError};
use lanecast_schema::{Prediction, Status, ValidationError, F_MAX, N_MODES};
use lanecastd::engine::Engine;

const TIMEOUT: Duration = Duration::from_secs(10);

fn assert_close(a: f32, b: f32, what: &str) {
    assert!((a - b).abs() <= 1e-5 * (1.0 + b.abs()), "{what}: daemon {a} vs in-process {b}");
}

fn assert_same_prediction(daemon: &Prediction, local: &Prediction) {
    assert_eq!(daemon.status(), Some(Status::Ok));
    assert_eq!(daemon.n_steps, local.n_steps);
    assert_eq!(daemon.model_version, local.model_version);
    let n = local.steps();
    for t in 0..n {
        for c in 0..3 {
            assert_close(daemon.lateral[t][c], local.lateral[t][c], "lateral");
            assert_close(daemon.longitudinal[t][c], local.longitudinal[t][c], "longitudinal");
        }
        let (a, b) = (daemon.fused[t], local.fused[t]);
        for k in 0..2 {
            assert_close(a.mu[k], b.mu[k], "fused mu");
            assert_close(a.sigma[k], b.sigma[k], "fused sigma");
        }
        assert_close(a.rho, b.rho, "fused rho");
    }
    for m in 0..N_MODES {
        assert_close(daemon.modes[m].probability, local.modes[m].probability, "mode probability");
        for t in 0..n {
            for k in 0..2 {
                assert_close(
                    daemon.modes[m].trajectory[t].mu[k],
                    local.modes[m].trajectory[t].mu[k],
                    "mode mu",
                );
            }
        }
    }
    for i in 0..9 {
        assert_close(daemon.interaction_history[i], local.interaction_history[i], "interaction");
        assert_close(daemon.interaction_future[i], local.interaction_future[i], "interaction future");
    }
}

/// Transport and batching change nothing: the daemon's answer equals the in-process forward
/// pass of the same weights on each group alone.
#[test]
fn daemon_prediction_equals_in_process_forward_pass() {
    let daemon = Daemon::spawn(&unique_service("equal"), &[]);
    let mut client = daemon.client();
    let groups: Vec<_> = (0..5).map(|i| sample_group(100 + i, 7, i)).collect();
    let served = predict_eventually(&mut client, &groups);
    assert_eq!(served.len(), groups.len());

    let mut engine = Engine::load(None).unwrap();
    for (group, daemon_pred) in groups.iter().zip(&served) {
        let local = engine.predict_batch(std::iter::once(group)).unwrap()[0];
        assert_eq!((daemon_pred.stream_id, daemon_pred.sequence), (group.stream_id, group.sequence));
        assert!(local.steps() > 0 && local.steps() <= F_MAX);
        assert_same_prediction(daemon_pred, &local);
    }
}

/// 4 clients in parallel, 1000 requests each of 1 to 32 groups: every response belongs to its
/// request, none lost or crossed.
///
/// The check is about routing, so by default only the first group of each request is a full
/// valid group and the others are cheap to reject (history too short: validated and answered
/// per group, never computed), which keeps the suite within two minutes on 2 cores while every
/// group still travels both ways through shared memory. `LANECAST_SOAK=1` makes every group
/// valid and runs 5x longer.
#[test]
fn four_parallel_clients_get_their_own_answers() {
    let daemon = Daemon::spawn(&unique_service("par"), &["--max-batch", "128", "--max-queue-groups", "512"]);
    let soak = std::env::var("LANECAST_SOAK").is_ok_and(|v| v == "1");
    let requests = if soak { 5000 } else { 1000 };
    let template = sample_group(1, 0, 0);
    let mut short = template;
    short.n_steps = 2;
    let threads: Vec<_> = (0..4u64)
        .map(|c| {
            let config = daemon.client_config().max_groups_per_request(32);
            std::thread::spawn(move || {
                let mut client = Client::connect(config).unwrap();
                let mut rng = Rng(0x5eed + c);
                let mut groups = Vec::with_capacity(32);
                for r in 0..requests {
                    let n = 1 + (rng.next_u64() % 32) as usize;
                    groups.clear();
                    groups.extend((0..n).map(|i| {
                        let mut g = if i == 0 || soak { template } else { short };
                        g.stream_id = c;
                        g.sequence = (r as u64) << 8 | i as u64;
                        g
                    }));
                    let view = client
                        .predict(&groups, TIMEOUT)
                        .unwrap_or_else(|e| panic!("client {c} request {r}: {e}"));
                    assert_eq!(view.len(), n, "client {c} request {r}: wrong number of predictions");
                    assert_eq!(view.request_id(), view.header().request_id);
                    for (i, p) in view.iter().enumerate() {
                        let want = if i == 0 || soak { Status::Ok } else { Status::Invalid };
                        assert_eq!(p.status(), Some(want), "client {c} request {r} group {i}");
                        assert_eq!(p.stream_id, c, "crossed response: client {c} got stream {}", p.stream_id);
                        assert_eq!(
                            p.sequence,
                            (r as u64) << 8 | i as u64,
                            "client {c} request {r} group {i}"
                        );
                    }
                }
            })
        })
        .collect();
    for t in threads {
        t.join().unwrap();
    }
    // The status record trails by up to a second.
    let mut counted = 0;
    for _ in 0..50 {
        counted = read_status(&daemon.service, TIMEOUT).unwrap().requests;
        if counted >= 4 * requests as u64 {
            break;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    assert!(counted >= 4 * requests as u64, "status counted {counted} requests");
}

/// A NaN in one group: that group is invalid with the reason, the others succeed, the next
/// request works, and the status service counts the reject.
#[test]
fn nan_group_is_invalid_and_others_succeed() {
    let daemon = Daemon::spawn(&unique_service("nan"), &[]);
    let mut client = daemon.client();
    let mut groups: Vec<_> = (0..3).map(|i| sample_group(10 + i, 1, i)).collect();
    groups[1].states[5][0].position[1] = f32::NAN;
    let served = predict_eventually(&mut client, &groups);
    assert_eq!(served[0].status(), Some(Status::Ok));
    assert_eq!(served[1].status(), Some(Status::Invalid));
    assert_eq!(served[1].error(), Some(ValidationError::NonFinite { step: 5, node: 0 }));
    assert_eq!(served[1].sequence, 1);
    assert_eq!(served[2].status(), Some(Status::Ok));

    let next = client.predict(&[sample_group(20, 1, 3)], TIMEOUT).unwrap();
    assert_eq!(next[0].status(), Some(Status::Ok));

    // A group too short for the model and one with a wrong sample period.
    let mut short = sample_group(21, 1, 4);
    short.n_steps = 4;
    let mut slow = sample_group(22, 1, 5);
    slow.sample_period_ns = 100_000_000;
    let served = client.predict(&[short, slow], TIMEOUT).unwrap();
    assert!(matches!(served[0].error(), Some(ValidationError::HistoryTooShort { have: 4, need: 16 })));
    assert!(matches!(served[1].error(), Some(ValidationError::SamplePeriodMismatch { .. })));

    // Counters reach the status service within its publishing period.
    let mut invalid = 0;
    for _ in 0..50 {
        let status = read_status(&daemon.service, TIMEOUT).unwrap();
        invalid = status.groups_by_status[Status::Invalid as usize];
        if invalid >= 3 {
            break;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    assert!(invalid >= 3, "status counted {invalid} invalid groups");
}

/// Too many groups for the daemon: the whole request is rejected with a clear error.
#[test]
fn too_many_groups_is_rejected_as_a_whole() {
    let daemon = Daemon::spawn(&unique_service("many"), &["--max-groups-per-request", "4"]);
    let mut client = Client::connect(daemon.client_config().max_groups_per_request(8)).unwrap();
    let groups: Vec<_> = (0..6).map(|i| sample_group(i, 0, i)).collect();
    match client.predict(&groups, TIMEOUT) {
        Err(ClientError::Rejected { detail, .. }) => assert!(detail.contains("max_groups_per_request")),
        other => panic!("expected a rejection, got {other:?}"),
    }
    assert_eq!(client.predict(&groups[..4], TIMEOUT).unwrap().len(), 4);
}

/// `RUST_LOG=lanecastd=debug` logs each forward pass, as daemon/README.md says (it once opened
/// a span with no event in it, and nothing was logged).
#[test]
fn debug_logging_shows_each_forward_pass() {
    let service = unique_service("debug");
    let child = Command::new(env!("CARGO_BIN_EXE_lanecastd"))
        .args(["--service", &service, "--wait", "block"])
        .env("RUST_LOG", "lanecastd=debug")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut daemon = Daemon { child, service };
    daemon.wait_ready();
    predict_eventually(&mut daemon.client(), &[sample_group(1, 0, 0)]);
    assert!(daemon.terminate().success());
    let mut stderr = String::new();
    daemon.child.stderr.take().unwrap().read_to_string(&mut stderr).unwrap();
    assert!(stderr.contains("forward pass groups=1 compute_us="), "{stderr}");
}

/// SIGTERM stops the daemon cleanly (exit status 0) and frees the name for the next one.
#[test]
fn sigterm_shuts_down_cleanly() {
    let service = unique_service("term");
    let mut daemon = Daemon::spawn(&service, &[]);
    let status = daemon.terminate();
    assert!(status.success(), "lanecastd exited with {status}");
    assert!(matches!(Client::connect(daemon.client_config()), Err(ClientError::NoDaemon { .. })));
    let again = Daemon::spawn(&service, &[]);
    let mut client = again.client();
    assert_eq!(predict_eventually(&mut client, &[sample_group(1, 0, 0)])[0].status(), Some(Status::Ok));
}

/// A bad weights file stops start-up with the model crate's message, naming the file.
#[test]
fn bad_weights_file_stops_startup() {
    let path = std::env::temp_dir().join(format!("lanecast-bad-{}.safetensors", std::process::id()));
    std::fs::write(&path, b"not a safetensors file").unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_lanecastd"))
        .args(["--service", &unique_service("bad"), "--weights"])
        .arg(&path)
        .output()
        .unwrap();
    let _ = std::fs::remove_file(&path);
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    let named = format!("loading weights file {}", path.display());
    assert!(stderr.contains(&named) && stderr.contains("not a safetensors file"), "stderr: {stderr}");
}

/// `--version` names the crate, the protocol, and the model version and config hash of the
/// model it would serve: the embedded one, or the one of `--weights`.
#[test]
fn version_names_the_model() {
    let version = |extra: &[&str]| {
        let out =
            Command::new(env!("CARGO_BIN_EXE_lanecastd")).arg("--version").args(extra).output().unwrap();
        (out.status.success(), String::from_utf8_lossy(&out.stdout).into_owned(), out.stderr)
    };
    let engine = Engine::load(None).unwrap();
    let (ok, text, _) = version(&[]);
    assert!(ok, "{text}");
    assert!(text.starts_with(&format!("lanecastd {} (protocol ", env!("CARGO_PKG_VERSION"))), "{text}");
    assert!(text.contains(&format!("model version {:016x} (embedded", engine.model_version())), "{text}");
    assert!(text.contains(&format!("config hash {:016x}", engine.config_hash())), "{text}");

    let path = std::env::temp_dir().join(format!("lanecast-version-{}.safetensors", std::process::id()));
    let mut bytes = lanecast_weights::DEFAULT_SAFETENSORS.to_vec();
    std::fs::write(&path, &bytes).unwrap();
    let (ok, text, _) = version(&["--weights", path.to_str().unwrap()]);
    assert!(ok && text.contains(&path.display().to_string()), "{text}");
    bytes.truncate(100);
    std::fs::write(&path, &bytes).unwrap();
    let (ok, _, stderr) = version(&["--weights", path.to_str().unwrap()]);
    let _ = std::fs::remove_file(&path);
    assert!(!ok, "a bad weights file fails --version too");
    assert!(String::from_utf8_lossy(&stderr).contains(&format!("loading weights file {}", path.display())));
}
