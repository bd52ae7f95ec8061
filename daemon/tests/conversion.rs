//! The validation and conversion path as a property: any group that passes validation converts
//! to a model input of finite numbers in the target-at-T frame, and the engine answers it with
//! either a finite `ok` prediction or `internal`, never an `ok` with a NaN or an infinity.
//! Scenes are in range value by value and arbitrary in combination (coincident vehicles,
//! standing traffic, a target alone, overrides).
#![allow(clippy::unwrap_used)]

use lanecast_schema::{IntentionOverride, Status, VehicleClass, VehicleGroup, VehicleState, N_NODES};
use std::sync::Arc;

use lanecast_engine::{Isa, Network, Session, SessionOptions};
use lanecast_model::NodeState;
use lanecastd::engine::{stage_group, Engine};
use proptest::prelude::*;

#[derive(Debug, Clone)]
struct Node {
    present: bool,
    pos: (f32, f32),
    vel: (f32, f32),
    class: u8,
    size: (f32, f32),
}

fn node() -> impl Strategy<Value = Node> {
    (
        any::<bool>(),
        (-150.0f32..150.0, -12.0f32..12.0),
        (0.0f32..60.0, -4.0f32..4.0),
        0u8..3,
        (0.5f32..20.0, 0.5f32..3.0),
    )
        .prop_map(|(present, pos, vel, class, size)| Node { present, pos, vel, class, size })
}

/// `spread` scales every position: 0 puts every vehicle on the target.
fn scene() -> impl Strategy<Value = (Vec<Node>, f32, u32, Option<(u8, u8)>)> {
    (
        prop::collection::vec(node(), N_NODES),
        prop_oneof![Just(0.0f32), Just(0.001), 0.0f32..1.0],
        16u32..=32,
        prop::option::of((0u8..3, 0u8..3)),
    )
}

fn group((nodes, spread, steps, intention): &(Vec<Node>, f32, u32, Option<(u8, u8)>)) -> VehicleGroup {
    let mut g = VehicleGroup {
        stream_id: 1,
        target_id: 1,
        sequence: 2,
        sample_period_ns: 200_000_000,
        n_steps: *steps,
        ..VehicleGroup::default()
    };
    for (i, n) in nodes.iter().enumerate() {
        if i != 0 && !n.present {
            continue;
        }
        let class = [VehicleClass::Car, VehicleClass::Truck, VehicleClass::Motorcycle][n.class as usize];
        for step in 0..*steps as usize {
            let t = step as f32 * 0.2;
            let pos = [spread * n.pos.0 + n.vel.0 * t, spread * n.pos.1 + n.vel.1 * t];
            g.states[step][i] = VehicleState::new(pos, [n.vel.0, n.vel.1], n.size.0, n.size.1, class);
        }
        g.node_ids[i] = 1 + i as u64;
    }
    for step in 0..*steps as usize {
        g.timestamps_ns[step] = (step as u64 + 1) * 200_000_000;
    }
    if let Some((lat, lon)) = intention {
        g.intention_override = IntentionOverride::from_classes(&[*lat; 25], &[*lon; 25]);
    }
    g
}

/// A one-group session of the shipped weights, to read back what `stage_group` staged.
fn staging_session() -> Session {
    let model = lanecast_model::Gimtp::from_safetensors_bytes(lanecast_weights::DEFAULT_SAFETENSORS).unwrap();
    let net = Arc::new(Network::from_model(&model, Isa::detect()).unwrap());
    Session::new(net, &SessionOptions { max_batch: 1, threads: 1, chunk: None, worker_cpu: None }).unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn valid_groups_convert_and_answer_finitely(s in scene()) {
        thread_local! {
            static ENGINE: std::cell::RefCell<Engine> = std::cell::RefCell::new(Engine::load(None).unwrap());
            static STAGING: std::cell::RefCell<Session> = std::cell::RefCell::new(staging_session());
        }
        let g = group(&s);
        ENGINE.with(|engine| {
            let mut engine = engine.borrow_mut();
            let limits = engine.limits();
            // Every generated scene is in range; the check is that validation agrees.
            prop_assert!(g.validate(&limits).is_ok(), "{:?}", g.validate(&limits));
            let history: Vec<[NodeState; N_NODES]> = STAGING.with(|s| {
                let mut s = s.borrow_mut();
                let mut slot = s.stage(0).unwrap();
                stage_group(&mut slot, &g, limits.history_steps).unwrap();
                slot.history_mut().to_vec()
            });
            prop_assert_eq!(history.len(), limits.history_steps);
            let target = history.last().unwrap()[0];
            prop_assert!(target.present && target.pos.length() < 1e-3, "target not at the origin: {:?}", target.pos);
            for nodes in &history {
                for n in nodes {
                    prop_assert!(n.pos.is_finite() && n.vel.is_finite());
                    prop_assert!(n.present || (n.pos == glam::Vec2::ZERO && n.vel == glam::Vec2::ZERO));
                }
            }
            let answers = engine.predict_batch(std::iter::once(&g)).unwrap();
            prop_assert_eq!(answers.len(), 1);
            let p = &answers[0];
            prop_assert_eq!((p.stream_id, p.sequence), (1, 2));
            match p.status() {
                Some(Status::Ok) => prop_assert!(p.is_finite(), "ok answer with a non-finite number for {:?}", s),
                Some(Status::Internal) => {}
                other => prop_assert!(false, "unexpected status {:?}", other),
            }
            Ok(())
        })?;
    }
}

/// A group the network's own checks refuse (here one that skipped validation: finite
/// coordinates whose re-centring overflows) is answered `internal` alone; the other groups of
/// its batch are answered `ok` (it once failed the whole batch, other clients' groups with it).
#[test]
fn a_refused_group_fails_alone() {
    let mut engine = Engine::load(None).unwrap();
    let plain = (
        vec![Node { present: true, pos: (0.0, 0.0), vel: (30.0, 0.0), class: 0, size: (4.5, 1.8) }; N_NODES],
        1.0,
        16,
        None,
    );
    let good = group(&plain);
    let mut poison = good;
    poison.target_id = 99;
    poison.states[0][0].position[0] = -3e38;
    poison.states[15][0].position[0] = 3e38;
    assert!(poison.validate(&engine.limits()).is_err(), "validation stops it before the engine");
    let batch = [&good, &poison, &good, &good];
    let answers = engine.predict_batch(batch.into_iter()).unwrap();
    let statuses: Vec<_> = answers.iter().map(|p| p.status()).collect();
    assert_eq!(statuses, [Some(Status::Ok), Some(Status::Internal), Some(Status::Ok), Some(Status::Ok)]);
    assert_eq!(answers[1].target_id, 99);
    assert!(answers.iter().all(|p| p.is_finite()));
    let (target, why) = engine.take_refused().unwrap();
    assert!(target == 99 && why.contains("non-finite position"), "{target}: {why}");
    assert!(engine.take_refused().is_none());
}
