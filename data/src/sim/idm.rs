//! Intelligent Driver Model (Treiber, Hennecke, Helbing 2000).

use super::driver::Driver;

/// Hard braking limit of the simulated vehicles, m/s^2.
pub const MAX_BRAKE: f32 = 9.0;

/// IDM acceleration behind a leader: `gap` bumper to bumper (m), `dv = v - v_leader`.
pub fn follow(d: &Driver, v: f32, gap: f32, dv: f32) -> f32 {
    let interaction =
        (d.s0 + (v * d.time_gap + v * dv / (2.0 * (d.a_max * d.b_comf).sqrt())).max(0.0)) / gap.max(0.1);
    (d.a_max * (1.0 - (v / d.v0).powi(4) - interaction * interaction)).max(-MAX_BRAKE)
}

/// IDM with the constant-acceleration heuristic (Kesting, Treiber, Helbing 2010, the "ACC
/// model"): behaves as IDM in car following but does not over-brake when a vehicle cuts in
/// at a small gap that is opening or closing slowly; that keeps merges from the on-ramp and
/// lane changes in dense traffic from stopping the lane. The driver's `coolness` blends the two
/// (0 plain IDM, 0.99 the published ACC value).
pub fn follow_acc(d: &Driver, v: f32, gap: f32, v_leader: f32, a_leader: f32) -> f32 {
    let idm = follow(d, v, gap, v - v_leader);
    let gap = gap.max(0.1);
    let a_l = a_leader.min(d.a_max);
    // The first case assumes a braking leader (it is 0/0 for a standing one).
    let cah = if a_l < 0.0 && v_leader * (v - v_leader) <= -2.0 * gap * a_l {
        v * v * a_l / (v_leader * v_leader - 2.0 * gap * a_l).max(1e-3)
    } else {
        let closing = (v - v_leader).max(0.0);
        a_l - closing * closing / (2.0 * gap)
    };
    if idm >= cah {
        idm
    } else {
        let b = d.b_comf;
        let c = d.coolness;
        ((1.0 - c) * idm + c * (cah + b * ((idm - cah) / b).tanh())).max(-MAX_BRAKE)
    }
}

/// IDM acceleration on a free road.
pub fn free(d: &Driver, v: f32) -> f32 {
    d.a_max * (1.0 - (v / d.v0).powi(4))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn brakes_when_close_and_accelerates_when_free() {
        let d = Driver::for_tests(crate::sim::driver::Following::Acc);
        assert!(free(&d, 0.0) > 1.1);
        assert!(follow(&d, 30.0, 5.0, 10.0) < -5.0);
        assert!(follow(&d, 20.0, 200.0, 0.0) > 0.0);
        // A cut-in at the same speed 15 m ahead: IDM panics, ACC brakes moderately.
        let idm = follow(&d, 30.0, 15.0, 0.0);
        let acc = follow_acc(&d, 30.0, 15.0, 30.0, 0.0);
        assert!(idm < -5.0 && acc > -3.0, "idm {idm} acc {acc}");
        // Closing in on a standing vehicle: ACC brakes at least as hard as a stop needs.
        let stop = follow_acc(&d, 5.0, 4.0, 0.0, 0.0);
        assert!(stop <= -25.0 / 8.0, "{stop}");
    }
}
