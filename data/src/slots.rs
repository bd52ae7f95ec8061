//! Node / slot order (ARCHITECTURE.md) and the slot assignment at the current step.
//!
//! Slot assignment, exactly: only vehicles on the target's carriageway in the lanes with
//! offset -1 (left), 0 (same) and +1 (right) and with a centre distance `|dx| <= range`
//! are candidates (`dx` = candidate centre minus target centre along the driving direction).
//! - Same lane: *preceding* is the candidate with the smallest `dx > 0`; *following* the one
//!   with the largest `dx <= 0`.
//! - Side lanes: a candidate is *alongside* when the longitudinal gap between its box and the
//!   target's box is at most [`ALONGSIDE_MARGIN`] (`|dx| <= (L_t + L_c) / 2 + margin`,
//!   overlapping boxes included); the alongside slot takes the one with the smallest `|dx|`.
//!   The remaining side-lane candidates fill *preceding* (smallest `dx > 0`) and *following*
//!   (largest `dx <= 0`).
//!
//! Ties are broken by the smaller key, so the result never depends on input order.

pub const TARGET: usize = 0;
pub const LEFT_PRECEDING: usize = 1;
pub const PRECEDING: usize = 2;
pub const RIGHT_PRECEDING: usize = 3;
pub const LEFT: usize = 4;
pub const RIGHT: usize = 5;
pub const LEFT_FOLLOWING: usize = 6;
pub const FOLLOWING: usize = 7;
pub const RIGHT_FOLLOWING: usize = 8;

/// Longitudinal gap between boxes up to which a side-lane vehicle counts as alongside, m.
pub const ALONGSIDE_MARGIN: f32 = 2.0;

/// Slot of (lane offset, longitudinal order): offset -1 left, order +1 preceding.
pub fn slot_at(lane_offset: i32, order: i32) -> Option<usize> {
    Some(match (lane_offset, order) {
        (-1, 1) => LEFT_PRECEDING,
        (0, 1) => PRECEDING,
        (1, 1) => RIGHT_PRECEDING,
        (-1, 0) => LEFT,
        (0, 0) => TARGET,
        (1, 0) => RIGHT,
        (-1, -1) => LEFT_FOLLOWING,
        (0, -1) => FOLLOWING,
        (1, -1) => RIGHT_FOLLOWING,
        _ => return None,
    })
}

/// A possible neighbour of the target at the current step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    /// Caller's handle (track index, vehicle id, ...); also the tie-breaker.
    pub key: usize,
    /// Candidate lane minus target lane (lanes counted from the left: -1 = left lane).
    pub lane_offset: i32,
    /// Candidate centre minus target centre along the driving direction, m.
    pub dx: f32,
    pub length: f32,
}

/// Fills the 8 neighbour slots (index 0, the target, stays `None`).
pub fn assign_slots(
    target_length: f32,
    candidates: impl IntoIterator<Item = Candidate>,
    range: f32,
) -> [Option<usize>; 9] {
    let mut best: [Option<(f32, usize)>; 9] = [None; 9];
    let mut side: Vec<Candidate> = Vec::new();
    for c in candidates {
        if c.lane_offset.abs() > 1 || c.dx.abs() > range || c.dx.is_nan() {
            continue;
        }
        if c.lane_offset == 0 {
            let order = if c.dx > 0.0 { 1 } else { -1 };
            offer(&mut best, slot_at(0, order), c.dx.abs(), c.key);
        } else {
            side.push(c);
        }
    }
    for offset in [-1, 1] {
        let lane: Vec<&Candidate> = side.iter().filter(|c| c.lane_offset == offset).collect();
        let alongside = lane
            .iter()
            .filter(|c| c.dx.abs() <= (target_length + c.length) / 2.0 + ALONGSIDE_MARGIN)
            .min_by(|a, b| a.dx.abs().total_cmp(&b.dx.abs()).then(a.key.cmp(&b.key)))
            .map(|c| c.key);
        if let Some(key) = alongside {
            best[slot_at(offset, 0).unwrap_or(TARGET)] = Some((0.0, key));
        }
        for c in lane.iter().filter(|c| Some(c.key) != alongside) {
            let order = if c.dx > 0.0 { 1 } else { -1 };
            offer(&mut best, slot_at(offset, order), c.dx.abs(), c.key);
        }
    }
    best[TARGET] = None;
    best.map(|b| b.map(|(_, key)| key))
}

fn offer(best: &mut [Option<(f32, usize)>; 9], slot: Option<usize>, dist: f32, key: usize) {
    let Some(slot) = slot else { return };
    let better = match best[slot] {
        None => true,
        Some((d, k)) => dist < d || (dist == d && key < k),
    };
    if better {
        best[slot] = Some((dist, key));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn c(key: usize, lane_offset: i32, dx: f32) -> Candidate {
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
        let s = assign_slots(4.5, scene, 100.0);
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
    fn order_does_not_matter() {
        let a = [c(1, -1, 2.0), c(2, -1, -2.0), c(3, 0, 10.0)];
        let mut b = a;
        b.reverse();
        assert_eq!(assign_slots(4.5, a, 100.0), assign_slots(4.5, b, 100.0));
        assert_eq!(assign_slots(4.5, a, 100.0)[LEFT], Some(1));
        assert_eq!(assign_slots(4.5, a, 100.0)[LEFT_FOLLOWING], Some(2));
    }
}
