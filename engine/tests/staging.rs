//! The session checks each staged group once: `check_staged` lets a caller answer a bad group
//! alone, and `run` re-checks only groups staged again since, so a group changed after its
//! check can never reach the kernels.

use std::sync::Arc;

use glam::Vec2;
use lanecast_engine::{EngineError, Isa, Network, Session, SessionOptions};
use lanecast_model::{Gimtp, NodeState};

type TestResult = Result<(), Box<dyn std::error::Error>>;

fn session() -> Result<Session, Box<dyn std::error::Error>> {
    let model = Gimtp::from_safetensors_bytes(lanecast_weights::DEFAULT_SAFETENSORS)?;
    let net = Arc::new(Network::from_model(&model, Isa::detect())?);
    Ok(Session::new(net, &SessionOptions { max_batch: 2, ..SessionOptions::default() })?)
}

/// Stages group `i`: the target driving at 25 m/s, with `x` as its last position.
fn stage(s: &mut Session, i: usize, x: f32) -> TestResult {
    let mut slot = s.stage(i)?;
    let history = slot.history_mut();
    let t = history.len();
    for (k, step) in history.iter_mut().enumerate() {
        step[0] = NodeState {
            pos: Vec2::new(x - 5.0 * (t - 1 - k) as f32, 0.0),
            vel: Vec2::new(25.0, 0.0),
            class: 0,
            present: true,
        };
    }
    slot.clear_override();
    Ok(())
}

fn refused(r: Result<(), EngineError>) -> bool {
    matches!(r, Err(EngineError::Input(_)))
}

#[test]
fn a_group_staged_again_after_its_check_is_checked_again() -> TestResult {
    let mut s = session()?;
    stage(&mut s, 0, 0.0)?;
    stage(&mut s, 1, f32::NAN)?;
    s.check_staged(0)?;
    assert!(refused(s.check_staged(1)), "a NaN position passed the check");
    assert!(refused(s.run(2)), "the run took a group its check refused");
    s.run(1)?;
    assert!(s.output(0).is_some_and(|o| o.lateral.iter().flatten().all(|p| p.is_finite())));

    // Checked, then staged anew with a NaN: the run must see the new contents.
    stage(&mut s, 0, f32::NAN)?;
    assert!(refused(s.run(1)), "a group changed after its check reached the kernels");
    stage(&mut s, 0, 0.0)?;
    s.run(1)?;
    Ok(())
}

/// A compute worker that cannot be pinned fails the session: it used to print a line outside
/// the log and run unpinned.
#[test]
fn a_worker_that_cannot_be_pinned_fails_the_session() -> TestResult {
    let model = Gimtp::from_safetensors_bytes(lanecast_weights::DEFAULT_SAFETENSORS)?;
    let net = Arc::new(Network::from_model(&model, Isa::detect())?);
    let opts =
        SessionOptions { max_batch: 2, threads: 2, worker_cpu: Some(1000), ..SessionOptions::default() };
    let e = Session::new(net, &opts).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.contains("cpu 1000"), "{e}");
    Ok(())
}
