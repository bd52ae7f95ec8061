//! The neighbour rule: which vehicles fill a target's 8 slots at the current step.
//!
//! Training samples (`lanecast-data`) and the client's frame builder both call
//! [`assign_slots`], so the daemon sees groups formed exactly like its training data.
//!
//! Only vehicles on the target's carriageway in the lanes with offset -1 (left), 0 (own) and
//! +1 (right) and with a centre distance `|dx| <= range` are candidates (`dx` = candidate
//! centre minus target centre along the driving direction).
//! - Own lane: *preceding* is the candidate with the smallest `dx > 0`; *following* the one
//!   with the largest `dx <= 0` (a vehicle at exactly the same x counts as following).
//! - Side lanes: a candidate is *alongside* when the longitudinal gap between its box and the
//!   target's box is at most [`ALONGSIDE_MARGIN_M`] (`|dx| <= (L_t + L_c) / 2 + margin`,
//!   overlapping boxes included); the alongside slot takes the one with the smallest `|dx|`.
//!   The other side-lane candidates fill *preceding* (smallest `dx > 0`) and *following*
//!   (largest `dx <= 0`).
//!
//! Ties are broken by the smaller key, so the result never depends on input order.

use crate::slot::{self, N_NODES};

/// Longitudinal gap between boxes up to which a side-lane vehicle counts as alongside, m.
pub const ALONGSIDE_MARGIN_M: f32 = 2.0;
/// Default neighbour range (centre distance along the road), m.
pub const NEIGHBOUR_RANGE_M: f32 = 100.0;

/// A possible neighbour of the target at the current step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate<K> {
    /// The caller's handle (track id, index, ...); also the tie-breaker.
    pub key: K,
    /// Candidate lane minus target lane (lanes counted from the left: -1 = left lane).
    pub lane_offset: i32,
    /// Candidate centre minus target centre along the driving direction, m.
    pub dx: f32,
    /// Candidate length along the driving direction, m.
    pub length: f32,
}

/// Fills the 8 neighbour slots from `candidates`; index 0 (the target) stays `None`.
pub fn assign_slots<K: Copy + Ord>(
    target_length: f32,
    candidates: &[Candidate<K>],
    range: f32,
) -> [Option<K>; N_NODES] {
    let mut best: [Option<(f32, K)>; N_NODES] = [None; N_NODES];
    let near = |c: &&Candidate<K>| c.lane_offset.unsigned_abs() <= 1 && c.dx.abs() <= range;
    for offset in [-1, 1] {
        let alongside = candidates
            .iter()
            .filter(near)
            .filter(|c| c.lane_offset == offset)
            .filter(|c| c.dx.abs() <= (target_length + c.length) / 2.0 + ALONGSIDE_MARGIN_M)
            .min_by(|a, b| a.dx.abs().total_cmp(&b.dx.abs()).then(a.key.cmp(&b.key)));
        if let (Some(c), Some(s)) = (alongside, slot::at(offset, 0)) {
            best[s] = Some((0.0, c.key));
        }
    }
    let alongside = [slot::LEFT, slot::RIGHT].map(|s| best[s].map(|(_, k)| k));
    for c in candidates.iter().filter(near) {
        if c.lane_offset != 0 && alongside.contains(&Some(c.key)) {
            continue;
        }
        let order = if c.dx > 0.0 { 1 } else { -1 };
        if let Some(s) = slot::at(c.lane_offset, order) {
            offer(&mut best[s], c.dx.abs(), c.key);
        }
    }
    best[slot::TARGET] = None;
    best.map(|b| b.map(|(_, key)| key))
}

fn offer<K: Copy + Ord>(best: &mut Option<(f32, K)>, dist: f32, key: K) {
    let better = match *best {
        None => true,
        Some((d, k)) => dist < d || (dist == d && key < k),
    };
    if better {
        *best = Some((dist, key));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::slot::*;

    fn c(key: u32, lane_offset: i32, dx: f32) -> Candidate<u32> {
        Candidate { key, lane_offset, dx, length: 4.5 }
    }

    #[test]
    fn hand_made_scene() {
        let scene = [
            c(10, 0, 30.0),
            c(11, 0, 60.0),
            c(12, 0, -25.0),
            c(20, -1, 1.0),
            c(21, -1, 20.0),
            c(22, -1, -40.0),
            c(23, -1, -15.0),
            c(30, 1, 6.0),
            c(31, 1, -12.0),
            c(40, 2, 0.0),
            c(41, 0, 500.0),
        ];
        let s = assign_slots(4.5, &scene, NEIGHBOUR_RANGE_M);
        assert_eq!(s[TARGET], None);
        assert_eq!(s[PRECEDING], Some(10));
        assert_eq!(s[FOLLOWING], Some(12));
        assert_eq!(s[LEFT], Some(20));
        assert_eq!(s[LEFT_PRECEDING], Some(21));
        assert_eq!(s[LEFT_FOLLOWING], Some(23));
        // 6 m centre distance = 1.5 m box gap: alongside.
        assert_eq!(s[RIGHT], Some(30));
        assert_eq!(s[RIGHT_PRECEDING], None);
        assert_eq!(s[RIGHT_FOLLOWING], Some(31));
    }

    #[test]
    fn order_does_not_matter_and_ties_go_to_the_smaller_key() {
        let a = [c(1, -1, 2.0), c(2, -1, -2.0), c(3, 0, 10.0), c(5, 0, -7.0), c(4, 0, -7.0)];
        let mut b = a;
        b.reverse();
        let s = assign_slots(4.5, &a, NEIGHBOUR_RANGE_M);
        assert_eq!(s, assign_slots(4.5, &b, NEIGHBOUR_RANGE_M));
        assert_eq!(s[LEFT], Some(1));
        assert_eq!(s[LEFT_FOLLOWING], Some(2));
        assert_eq!(s[FOLLOWING], Some(4));
    }

    #[test]
    fn same_x_in_own_lane_is_following_and_range_is_inclusive() {
        let s = assign_slots(4.5, &[c(1, 0, 0.0), c(2, 0, 100.0), c(3, 0, -100.5)], 100.0);
        assert_eq!(s[FOLLOWING], Some(1));
        assert_eq!(s[PRECEDING], Some(2));
        let nan = assign_slots(4.5, &[c(1, 0, f32::NAN)], 100.0);
        assert_eq!(nan, [None; N_NODES]);
    }
}
