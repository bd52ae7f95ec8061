//! Every way a group can be wrong, and that no byte pattern makes validation panic.

use lanecast_schema::*;
use proptest::prelude::*;

const PERIOD_NS: u64 = 200_000_000;
const LIMITS: ModelLimits = ModelLimits { history_steps: 16, future_steps: 25, sample_period_ns: PERIOD_NS };

/// Target at 25 m/s with a preceding car 30 m ahead and a slower truck on the right.
fn highway_group() -> VehicleGroup {
    let mut g = VehicleGroup { n_steps: 16, sample_period_ns: PERIOD_NS, target_id: 7, ..Default::default() };
    for step in 0..16 {
        let t = step as f32 * 0.2;
        g.timestamps_ns[step] = 1_000_000_000 + step as u64 * PERIOD_NS;
        g.states[step][slot::TARGET] =
            VehicleState::new([25.0 * t, 0.0], [25.0, 0.0], 4.5, 1.8, VehicleClass::Car);
        g.states[step][slot::PRECEDING] =
            VehicleState::new([30.0 + 24.0 * t, 0.1], [24.0, 0.0], 4.6, 1.9, VehicleClass::Car);
        g.states[step][slot::RIGHT] =
            VehicleState::new([5.0 + 22.0 * t, -3.6], [22.0, 0.0], 16.0, 2.5, VehicleClass::Truck)
                .with_acceleration([0.1, 0.0]);
    }
    g
}

fn err(g: &VehicleGroup) -> ValidationError {
    g.validate(&LIMITS).expect_err("group should be rejected")
}

#[test]
fn a_plausible_group_is_valid() {
    assert_eq!(highway_group().validate(&LIMITS), Ok(()));
    let mut longer = highway_group();
    longer.n_steps = 20;
    for step in 16..20 {
        longer.timestamps_ns[step] = longer.timestamps_ns[step - 1] + PERIOD_NS;
        longer.states[step] = longer.states[15];
    }
    assert_eq!(longer.validate(&LIMITS), Ok(()), "more history than needed is fine");
}

#[test]
fn counts_beyond_capacity() {
    let mut g = highway_group();
    g.n_steps = T_MAX as u32 + 1;
    assert_eq!(err(&g), ValidationError::TooManySteps { n_steps: 33, capacity: 32 });
    g.n_steps = u32::MAX;
    assert!(matches!(err(&g), ValidationError::TooManySteps { .. }));
}

#[test]
fn history_shorter_than_the_model_needs() {
    let mut g = highway_group();
    g.n_steps = 15;
    assert_eq!(err(&g), ValidationError::HistoryTooShort { have: 15, need: 16 });
    g.n_steps = 0;
    assert_eq!(err(&g), ValidationError::HistoryTooShort { have: 0, need: 16 });
}

#[test]
fn sample_period_must_match_the_model() {
    let mut g = highway_group();
    g.sample_period_ns = 100_000_000;
    assert_eq!(err(&g), ValidationError::SamplePeriodMismatch { got_ns: 100_000_000, want_ns: PERIOD_NS });
    g.sample_period_ns = PERIOD_NS + PERIOD_NS / 100;
    assert_eq!(g.validate(&LIMITS), Ok(()), "1 % jitter in the nominal period is tolerated");
}

#[test]
fn timestamps_must_increase() {
    let mut g = highway_group();
    g.timestamps_ns[5] = g.timestamps_ns[4];
    assert_eq!(err(&g), ValidationError::NonIncreasingTimestamps { step: 5 });
    let mut g = highway_group();
    g.timestamps_ns[15] = 0;
    assert_eq!(err(&g), ValidationError::NonIncreasingTimestamps { step: 15 });
}

#[test]
fn non_finite_numbers() {
    let cases: [fn(&mut VehicleState); 5] = [
        |s| s.position[0] = f32::NAN,
        |s| s.velocity[1] = f32::INFINITY,
        |s| s.length = f32::NAN,
        |s| s.width = f32::NEG_INFINITY,
        |s| s.acceleration[0] = f32::NAN,
    ];
    for (i, poison) in cases.iter().enumerate() {
        let mut g = highway_group();
        poison(&mut g.states[3][slot::RIGHT]);
        assert_eq!(err(&g), ValidationError::NonFinite { step: 3, node: 5 }, "case {i}");
    }
}

#[test]
fn garbage_in_an_empty_slot_or_unflagged_acceleration_is_ignored() {
    let mut g = highway_group();
    g.states[2][slot::LEFT].position = [f32::NAN, 1e30];
    g.states[2][slot::PRECEDING].acceleration = [f32::NAN; 2];
    assert_eq!(g.validate(&LIMITS), Ok(()));
}

#[test]
fn unknown_class_and_bad_dimensions() {
    let mut g = highway_group();
    g.states[0][slot::PRECEDING].class = 9;
    assert_eq!(err(&g), ValidationError::UnknownClass { step: 0, node: 2, class: 9 });
    let mut g = highway_group();
    g.states[1][slot::PRECEDING].length = 0.0;
    assert_eq!(err(&g), ValidationError::BadDimensions { step: 1, node: 2 });
    let mut g = highway_group();
    g.states[1][slot::TARGET].width = -1.8;
    assert_eq!(err(&g), ValidationError::BadDimensions { step: 1, node: 0 });
}

#[test]
fn absurd_speed() {
    let mut g = highway_group();
    g.states[7][slot::PRECEDING].velocity = [80.0, 80.0];
    assert!(matches!(err(&g), ValidationError::TooFast { step: 7, node: 2, speed } if speed > 113.0));
}

#[test]
fn target_must_be_there() {
    let mut g = highway_group();
    g.states[15][slot::TARGET].flags = 0;
    assert_eq!(err(&g), ValidationError::NoTarget);
    let mut g = highway_group();
    g.states[4][slot::TARGET].flags = 0;
    assert_eq!(err(&g), ValidationError::TargetMissing { step: 4 });
}

#[test]
fn vehicle_too_far_from_the_target() {
    let mut g = highway_group();
    g.states[9][slot::PRECEDING].position[0] += 1500.0;
    assert!(matches!(err(&g), ValidationError::TooFar { step: 9, node: 2, distance } if distance > 1000.0));
}

/// Each coordinate finite, but far apart: re-centring on the target would overflow to
/// infinity (a forged group once failed the whole batch, other clients' groups with it).
#[test]
fn target_far_from_where_it_is_now() {
    let mut g = highway_group();
    g.states[0][slot::TARGET].position[0] = -3e38;
    g.states[15][slot::TARGET].position[0] = 3e38;
    assert!(matches!(err(&g), ValidationError::TargetMoved { step: 0, distance } if distance.is_infinite()));
    let mut g = highway_group();
    g.states[3][slot::TARGET].position[1] += 1200.0;
    assert!(matches!(err(&g), ValidationError::TargetMoved { step: 3, distance } if distance > 1000.0));
    let mut g = highway_group();
    g.states[9][slot::PRECEDING].position[0] = 3e38;
    g.states[9][slot::TARGET].position[0] = -3e38;
    assert!(matches!(err(&g), ValidationError::TargetMoved { step: 9, .. }));
}

#[test]
fn intention_override() {
    let mut g = highway_group();
    g.intention_override = IntentionOverride::from_classes(&[1; 25], &[0; 25]);
    assert_eq!(g.validate(&LIMITS), Ok(()));
    g.intention_override = IntentionOverride::from_classes(&[1; 10], &[0; 10]);
    assert_eq!(err(&g), ValidationError::OverrideLength { got: 10, want: 25 });
    g.intention_override = IntentionOverride::from_classes(&[1; 25], &[7; 25]);
    assert_eq!(err(&g), ValidationError::BadOverride { step: 0 });
    g.intention_override = IntentionOverride::from_classes(&[0; 25], &[0; 25]);
    g.intention_override.lateral[24] = [0.5, 0.6, -0.1];
    assert_eq!(err(&g), ValidationError::BadOverride { step: 24 });
    g.intention_override.lateral[24] = [0.5, 0.5, f32::NAN];
    assert_eq!(err(&g), ValidationError::BadOverride { step: 24 });
    g.intention_override.n_steps = u32::MAX;
    assert!(matches!(err(&g), ValidationError::OverrideLength { .. }));
}

#[test]
fn errors_survive_the_wire() {
    let all = [
        ValidationError::TooManySteps { n_steps: 40, capacity: 32 },
        ValidationError::HistoryTooShort { have: 3, need: 16 },
        ValidationError::SamplePeriodMismatch { got_ns: 100_000_000, want_ns: 200_000_000 },
        ValidationError::NonIncreasingTimestamps { step: 4 },
        ValidationError::NonFinite { step: 1, node: 8 },
        ValidationError::UnknownClass { step: 2, node: 3, class: 200 },
        ValidationError::BadDimensions { step: 0, node: 1 },
        ValidationError::TooFast { step: 5, node: 6, speed: 150.5 },
        ValidationError::NoTarget,
        ValidationError::TargetMissing { step: 9 },
        ValidationError::TooFar { step: 2, node: 4, distance: 1234.5 },
        ValidationError::OverrideLength { got: 3, want: 25 },
        ValidationError::BadOverride { step: 11 },
        ValidationError::TargetMoved { step: 3, distance: 1500.25 },
    ];
    for e in all {
        let mut p = Prediction::default();
        p.set_invalid(&e);
        assert_eq!(p.status(), Some(Status::Invalid));
        assert_eq!(p.error(), Some(e));
        assert!(!e.to_string().is_empty());
    }
    assert_eq!(ValidationError::from_wire(999, [0; 3], 0.0), ValidationError::Unknown { code: 999 });
}

fn to_bytes(g: &VehicleGroup) -> Vec<u8> {
    // SAFETY: VehicleGroup is repr(C) plain data without padding (pinned in layout.rs).
    unsafe { std::slice::from_raw_parts((g as *const VehicleGroup).cast::<u8>(), size_of::<VehicleGroup>()) }
        .to_vec()
}

fn from_bytes(bytes: &[u8]) -> VehicleGroup {
    assert_eq!(bytes.len(), size_of::<VehicleGroup>());
    // SAFETY: every bit pattern is a valid VehicleGroup: all fields are integers or floats.
    unsafe { std::ptr::read_unaligned(bytes.as_ptr().cast::<VehicleGroup>()) }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn random_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), size_of::<VehicleGroup>())) {
        let _ = from_bytes(&bytes).validate(&LIMITS);
    }

    /// Random bytes alone fail at the first check; mutate a valid group to reach the rest.
    #[test]
    fn mutated_groups_never_panic(edits in prop::collection::vec((0..size_of::<VehicleGroup>(), any::<u8>()), 1..64)) {
        let mut bytes = to_bytes(&highway_group());
        for (at, value) in edits {
            bytes[at] = value;
        }
        let g = from_bytes(&bytes);
        if let Err(e) = g.validate(&LIMITS) {
            let (code, detail, value) = e.to_wire();
            prop_assert_eq!(ValidationError::from_wire(code, detail, value).to_wire().0, code);
        }
    }
}
