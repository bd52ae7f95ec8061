//! The Krauß car-following model (S. Krauß, "Microscopic Modeling of Traffic Flow:
//! Investigation of Collision Free Vehicle Dynamics", DLR 1998), a safe-speed model of the
//! Gipps family. Its drivers accelerate at nearly full `a_max` until the desired speed and
//! follow at the speed that lets them stop behind a braking leader, where IDM/ACC drivers
//! ease into their desired speed. Opt-in (`Population::krauss_share`, `lanecast simulate
//! --krauss-share`): data/README.md says why the profiles do not use it.

use super::driver::Driver;
use super::idm::MAX_BRAKE;

/// The horizon over which a Krauß driver closes the gap to the speed it wants, s: the
/// model's update step (SUMO's default is 1 s; 0.1 s is the step of the finer runs).
const REACTION_STEP_S: f32 = 0.1;

/// Deceleration the model assumes both drivers can brake at, m/s^2.
fn braking(d: &Driver) -> f32 {
    (2.0 * d.b_comf).min(MAX_BRAKE)
}

/// The acceleration that reaches `v_wanted` within one reaction step, within the limits.
fn towards(d: &Driver, v: f32, v_wanted: f32) -> f32 {
    let v_next = v_wanted.min(v + d.a_max * REACTION_STEP_S).min(d.v0).max(0.0);
    ((v_next - v) / REACTION_STEP_S).clamp(-MAX_BRAKE, d.a_max)
}

/// Krauß acceleration behind a leader: `gap` bumper to bumper (m). The safe speed is
/// `v_l + (g - v_l tau) / ((v + v_l) / (2 b) + tau)` with the driver's time gap as `tau`.
pub fn follow(d: &Driver, v: f32, gap: f32, v_leader: f32) -> f32 {
    let b = braking(d);
    let gap = (gap - d.s0).max(0.0);
    let v_safe = v_leader + (gap - v_leader * d.time_gap) / ((v + v_leader) / (2.0 * b) + d.time_gap);
    towards(d, v, v_safe)
}

/// Krauß acceleration on a free road.
pub fn free(d: &Driver, v: f32) -> f32 {
    towards(d, v, d.v0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::driver::Following;

    fn driver() -> Driver {
        Driver { v0: 30.0, time_gap: 1.0, a_max: 2.6, b_comf: 2.25, ..Driver::for_tests(Following::Krauss) }
    }

    #[test]
    fn accelerates_fully_until_the_desired_speed() {
        let d = driver();
        assert_eq!(free(&d, 20.0), 2.6);
        assert_eq!(free(&d, 29.0), 2.6);
        assert!(free(&d, 29.9) < 1.1 && free(&d, 29.9) > 0.9);
        assert_eq!(free(&d, 30.0), 0.0);
    }

    #[test]
    fn follows_at_the_safe_speed_and_brakes_for_a_close_leader() {
        let d = driver();
        // 30 m/s behind a leader at 30 m/s: the safe gap is about v tau + s0 = 32 m.
        assert!(follow(&d, 30.0, 40.0, 30.0) >= 0.0);
        assert!(follow(&d, 30.0, 20.0, 30.0) < -1.0);
        // A standing leader 10 m ahead at 15 m/s: full braking.
        assert_eq!(follow(&d, 15.0, 10.0, 0.0), -MAX_BRAKE);
        // A far leader does not matter.
        assert_eq!(follow(&d, 20.0, 500.0, 20.0), free(&d, 20.0));
    }
}
