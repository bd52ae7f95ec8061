//! Validation of a [`VehicleGroup`] against the limits of the loaded model.
//!
//! The daemon validates only its private copy of a request (never shared memory that a
//! client could still be writing) and never indexes with a count it has not checked.

use crate::{VehicleClass, VehicleGroup, VehicleState, F_MAX, MAX_DISTANCE_M, MAX_SPEED_MPS, T_MAX};

/// What the loaded model needs of a group.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ModelLimits {
    pub history_steps: usize,
    pub future_steps: usize,
    pub sample_period_ns: u64,
}

/// Accepted deviation of a group's sample period from the model's, as a fraction.
const PERIOD_TOLERANCE: f64 = 0.02;
/// Accepted deviation of an override's probabilities from summing to one.
const PROBABILITY_TOLERANCE: f32 = 1e-3;

/// Every way a group can be wrong.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum ValidationError {
    #[error("n_steps {n_steps} exceeds the capacity of {capacity} history steps")]
    TooManySteps { n_steps: u32, capacity: u32 },
    #[error("history has {have} steps, the model needs {need}")]
    HistoryTooShort { have: u32, need: u32 },
    #[error("sample period {got_ns} ns does not match the model's {want_ns} ns")]
    SamplePeriodMismatch { got_ns: u64, want_ns: u64 },
    #[error("timestamp of step {step} does not increase")]
    NonIncreasingTimestamps { step: u32 },
    #[error("non-finite number at step {step}, node {node}")]
    NonFinite { step: u32, node: u32 },
    #[error("unknown vehicle class {class} at step {step}, node {node}")]
    UnknownClass { step: u32, node: u32, class: u32 },
    #[error("length and width must be positive at step {step}, node {node}")]
    BadDimensions { step: u32, node: u32 },
    #[error("speed {speed} m/s above the limit at step {step}, node {node}")]
    TooFast { step: u32, node: u32, speed: f32 },
    #[error("no target vehicle at the current step")]
    NoTarget,
    #[error("target vehicle missing at history step {step}")]
    TargetMissing { step: u32 },
    #[error("vehicle {distance} m from the target at step {step}, node {node}")]
    TooFar { step: u32, node: u32, distance: f32 },
    #[error("intention override has {got} steps, the model predicts {want}")]
    OverrideLength { got: u32, want: u32 },
    #[error("target {distance} m from its current position at history step {step}")]
    TargetMoved { step: u32, distance: f32 },
    #[error("intention override at future step {step} is not a probability distribution")]
    BadOverride { step: u32 },
    #[error("unknown validation error code {code}")]
    Unknown { code: u32 },
}

impl VehicleGroup {
    /// Checks everything the daemon relies on; returns the first problem found.
    pub fn validate(&self, limits: &ModelLimits) -> Result<(), ValidationError> {
        self.check_counts(limits)?;
        self.check_timing(limits)?;
        for (step, nodes) in self.steps().iter().enumerate() {
            for (node, state) in nodes.iter().enumerate() {
                check_state(state, step as u32, node as u32)?;
            }
        }
        self.check_target()?;
        self.check_distances()?;
        self.check_override(limits)
    }

    fn check_counts(&self, limits: &ModelLimits) -> Result<(), ValidationError> {
        if self.n_steps as usize > T_MAX {
            return Err(ValidationError::TooManySteps { n_steps: self.n_steps, capacity: T_MAX as u32 });
        }
        if (self.n_steps as usize) < limits.history_steps {
            return Err(ValidationError::HistoryTooShort {
                have: self.n_steps,
                need: limits.history_steps as u32,
            });
        }
        Ok(())
    }

    fn check_timing(&self, limits: &ModelLimits) -> Result<(), ValidationError> {
        let want = limits.sample_period_ns as f64;
        if (self.sample_period_ns as f64 - want).abs() > want * PERIOD_TOLERANCE {
            return Err(ValidationError::SamplePeriodMismatch {
                got_ns: self.sample_period_ns,
                want_ns: limits.sample_period_ns,
            });
        }
        let stamps = &self.timestamps_ns[..self.steps().len()];
        match stamps.windows(2).position(|w| w[1] <= w[0]) {
            Some(i) => Err(ValidationError::NonIncreasingTimestamps { step: i as u32 + 1 }),
            None => Ok(()),
        }
    }

    fn check_target(&self) -> Result<(), ValidationError> {
        let steps = self.steps();
        if !steps.last().is_some_and(|nodes| nodes[0].is_present()) {
            return Err(ValidationError::NoTarget);
        }
        match steps.iter().position(|nodes| !nodes[0].is_present()) {
            Some(step) => Err(ValidationError::TargetMissing { step: step as u32 }),
            None => Ok(()),
        }
    }

    /// Every present vehicle within [`MAX_DISTANCE_M`] of the target at its step, and the
    /// target within it of where it is now: positions are then re-centred on the target's
    /// current one without overflow, whatever their absolute size.
    fn check_distances(&self) -> Result<(), ValidationError> {
        let [nx, ny] = self.steps().last().map_or([0.0; 2], |nodes| nodes[0].position);
        for (step, nodes) in self.steps().iter().enumerate() {
            let [tx, ty] = nodes[0].position;
            let moved = (tx - nx).hypot(ty - ny);
            if moved > MAX_DISTANCE_M {
                return Err(ValidationError::TargetMoved { step: step as u32, distance: moved });
            }
            for (node, state) in nodes.iter().enumerate().skip(1).filter(|(_, s)| s.is_present()) {
                let distance = (state.position[0] - tx).hypot(state.position[1] - ty);
                if distance > MAX_DISTANCE_M {
                    return Err(ValidationError::TooFar { step: step as u32, node: node as u32, distance });
                }
            }
        }
        Ok(())
    }

    fn check_override(&self, limits: &ModelLimits) -> Result<(), ValidationError> {
        let o = &self.intention_override;
        if o.n_steps == 0 {
            return Ok(());
        }
        if o.n_steps as usize != limits.future_steps || o.n_steps as usize > F_MAX {
            return Err(ValidationError::OverrideLength { got: o.n_steps, want: limits.future_steps as u32 });
        }
        let steps = o.lateral.iter().zip(&o.longitudinal).take(o.n_steps as usize);
        match steps.into_iter().position(|(lat, lon)| !is_distribution(lat) || !is_distribution(lon)) {
            Some(step) => Err(ValidationError::BadOverride { step: step as u32 }),
            None => Ok(()),
        }
    }
}

fn check_state(state: &VehicleState, step: u32, node: u32) -> Result<(), ValidationError> {
    if !state.is_present() {
        return Ok(());
    }
    let mut numbers = state.position.iter().chain(&state.velocity).chain([&state.length, &state.width]);
    let acceleration_ok = !state.has_acceleration() || state.acceleration.iter().all(|a| a.is_finite());
    if !numbers.all(|v| v.is_finite()) || !acceleration_ok {
        return Err(ValidationError::NonFinite { step, node });
    }
    if VehicleClass::from_index(state.class).is_none() {
        return Err(ValidationError::UnknownClass { step, node, class: state.class as u32 });
    }
    if state.length <= 0.0 || state.width <= 0.0 {
        return Err(ValidationError::BadDimensions { step, node });
    }
    let speed = state.velocity[0].hypot(state.velocity[1]);
    if speed > MAX_SPEED_MPS {
        return Err(ValidationError::TooFast { step, node, speed });
    }
    Ok(())
}

fn is_distribution(p: &[f32; 3]) -> bool {
    p.iter().all(|v| v.is_finite() && *v >= 0.0)
        && (p.iter().sum::<f32>() - 1.0).abs() <= PROBABILITY_TOLERANCE
}

impl ValidationError {
    /// The error as (code, details, value) for [`crate::Prediction`].
    pub fn to_wire(&self) -> (u32, [u32; 3], f32) {
        use ValidationError::*;
        match *self {
            TooManySteps { n_steps, capacity } => (1, [n_steps, capacity, 0], 0.0),
            HistoryTooShort { have, need } => (2, [have, need, 0], 0.0),
            SamplePeriodMismatch { got_ns, want_ns } => (3, [micros(got_ns), micros(want_ns), 0], 0.0),
            NonIncreasingTimestamps { step } => (4, [step, 0, 0], 0.0),
            NonFinite { step, node } => (5, [step, node, 0], 0.0),
            UnknownClass { step, node, class } => (6, [step, node, class], 0.0),
            BadDimensions { step, node } => (7, [step, node, 0], 0.0),
            TooFast { step, node, speed } => (8, [step, node, 0], speed),
            NoTarget => (9, [0; 3], 0.0),
            TargetMissing { step } => (10, [step, 0, 0], 0.0),
            TooFar { step, node, distance } => (11, [step, node, 0], distance),
            OverrideLength { got, want } => (12, [got, want, 0], 0.0),
            BadOverride { step } => (13, [step, 0, 0], 0.0),
            TargetMoved { step, distance } => (14, [step, 0, 0], distance),
            Unknown { code } => (code, [0; 3], 0.0),
        }
    }

    /// Inverse of [`Self::to_wire`]; unknown codes map to [`ValidationError::Unknown`].
    pub fn from_wire(code: u32, d: [u32; 3], value: f32) -> Self {
        use ValidationError::*;
        match code {
            1 => TooManySteps { n_steps: d[0], capacity: d[1] },
            2 => HistoryTooShort { have: d[0], need: d[1] },
            3 => SamplePeriodMismatch { got_ns: d[0] as u64 * 1000, want_ns: d[1] as u64 * 1000 },
            4 => NonIncreasingTimestamps { step: d[0] },
            5 => NonFinite { step: d[0], node: d[1] },
            6 => UnknownClass { step: d[0], node: d[1], class: d[2] },
            7 => BadDimensions { step: d[0], node: d[1] },
            8 => TooFast { step: d[0], node: d[1], speed: value },
            9 => NoTarget,
            10 => TargetMissing { step: d[0] },
            11 => TooFar { step: d[0], node: d[1], distance: value },
            12 => OverrideLength { got: d[0], want: d[1] },
            13 => BadOverride { step: d[0] },
            14 => TargetMoved { step: d[0], distance: value },
            code => Unknown { code },
        }
    }
}

/// Sample periods travel on the wire in microseconds (a u32 holds up to ~71 min).
fn micros(ns: u64) -> u32 {
    (ns / 1000).min(u32::MAX as u64) as u32
}
