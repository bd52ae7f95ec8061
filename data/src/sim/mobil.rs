//! MOBIL lane-change decision (Kesting, Treiber, Helbing 2007) with a keep-right bias.

/// Thresholds shared by all drivers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MobilParams {
    /// Minimum advantage for a change, m/s^2.
    pub threshold: f32,
    /// Extra advantage needed to go left (and granted to go right), m/s^2.
    pub keep_right_bias: f32,
    /// The new follower may not have to brake harder than this, m/s^2.
    pub safe_brake: f32,
    /// Minimum bumper-to-bumper gap to the new leader and new follower, m.
    pub min_gap: f32,
    /// Constant deceleration that must suffice to remove a closing speed within the gap,
    /// whatever the urgency (car-following models react late to a cut-in), m/s^2.
    pub kinematic_brake: f32,
}

impl Default for MobilParams {
    fn default() -> Self {
        Self { threshold: 0.3, keep_right_bias: 0.25, safe_brake: 3.0, min_gap: 2.0, kinematic_brake: 2.0 }
    }
}

/// The accelerations MOBIL compares, now and after the change.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Change {
    pub to_left: bool,
    pub own_now: f32,
    pub own_after: f32,
    /// Follower in the target lane (0, 0 if none).
    pub new_follower_now: f32,
    pub new_follower_after: f32,
    /// Follower in the current lane (0, 0 if none).
    pub old_follower_now: f32,
    pub old_follower_after: f32,
    pub gap_front: f32,
    pub gap_back: f32,
    /// Closing speed on the new leader (own speed minus its speed), m/s.
    pub closing_front: f32,
    /// Closing speed of the new follower on us, m/s.
    pub closing_back: f32,
    /// Extra incentive of a mandatory change (merging from the on-ramp), m/s^2.
    pub urgency: f32,
}

/// The incentive of a safe change that beats the threshold, else `None`.
pub fn evaluate(c: &Change, politeness: f32, p: &MobilParams) -> Option<f32> {
    let min_gap = if c.urgency > 0.0 { p.min_gap * 0.5 } else { p.min_gap };
    let safe_brake = p.safe_brake + 0.5 * c.urgency.min(2.0);
    let brakes_hard = c.new_follower_after < -safe_brake || c.own_after < -safe_brake;
    let needs = |closing: f32, gap: f32| closing.max(0.0).powi(2) / (2.0 * (gap - min_gap).max(0.01));
    let closes_fast = needs(c.closing_front, c.gap_front).max(needs(c.closing_back, c.gap_back));
    if brakes_hard || closes_fast > p.kinematic_brake || c.gap_front < min_gap || c.gap_back < min_gap {
        return None;
    }
    let bias = if c.to_left { p.keep_right_bias } else { -p.keep_right_bias };
    let others = (c.new_follower_after - c.new_follower_now) + (c.old_follower_after - c.old_follower_now);
    let incentive = c.own_after - c.own_now + politeness * others + c.urgency;
    (incentive > p.threshold + bias).then_some(incentive - bias)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn change(own_gain: f32) -> Change {
        Change {
            to_left: true,
            own_now: -1.0,
            own_after: -1.0 + own_gain,
            new_follower_now: 0.2,
            new_follower_after: 0.0,
            old_follower_now: 0.0,
            old_follower_after: 0.3,
            gap_front: 30.0,
            gap_back: 20.0,
            closing_front: 0.0,
            closing_back: 5.0,
            urgency: 0.0,
        }
    }

    #[test]
    fn incentive_and_safety() {
        let p = MobilParams::default();
        assert!(evaluate(&change(1.0), 0.3, &p).is_some());
        assert!(evaluate(&change(0.1), 0.3, &p).is_none());
        let unsafe_change = Change { new_follower_after: -5.0, ..change(3.0) };
        assert!(evaluate(&unsafe_change, 0.3, &p).is_none());
        let tight = Change { gap_back: 0.5, ..change(3.0) };
        assert!(evaluate(&tight, 0.3, &p).is_none());
        let fast_follower = Change { closing_back: 12.0, ..change(3.0) };
        assert!(evaluate(&fast_follower, 0.3, &p).is_none());
    }
}
