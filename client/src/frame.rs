//! The frame builder: tracked objects at each tick -> [`VehicleGroup`]s.
//!
//! Slots are chosen at the current (last) tick by the neighbour rule of the training data
//! (`lanecast_vocab::neighbours`: lane assignment and longitudinal order); each slot's vehicle
//! is then followed back through the history ring buffer by its track id, so a slot's history
//! is the history of the vehicle that holds the slot now. Positions are copied as given (the
//! daemon moves the origin to the target at the last step, the target-at-T frame of
//! ARCHITECTURE.md); velocities are estimated from the positions with the causal estimator of
//! `lanecast_vocab::kinematics`, exactly as the readers make the training data, so the
//! tracker's own velocities never reach the model. An object seen at only one tick of the estimator's
//! window has no velocity yet: it is not a candidate for a slot and its state at that tick is
//! absent, as in the training samples.

use std::collections::VecDeque;

use lanecast_schema::{slot, VehicleClass, VehicleGroup, VehicleState, N_NODES, T_MAX};
use lanecast_vocab::kinematics;
use lanecast_vocab::neighbours::{self, Candidate, NEIGHBOUR_RANGE_M};

/// One tracked object at one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackedObject {
    /// Track id; must be non-zero (0 marks an empty slot on the wire).
    pub id: u64,
    /// Box centre in metres; x along the driving direction, y positive to the left.
    pub position: [f32; 2],
    pub length: f32,
    pub width: f32,
    pub class: VehicleClass,
    /// Lane index, increasing from left to right (the left neighbour lane of lane `k` is
    /// `k - 1`).
    pub lane: i32,
}

/// Settings of a [`FrameBuilder`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameBuilderConfig {
    /// History steps sent (the model's T, 16 by default; at most [`T_MAX`]).
    pub history_len: usize,
    /// Tick period in ns (the model's dt, 200 ms by default). Ticks are placed on this grid by
    /// their timestamps, so a tick that was never pushed is a missing step.
    pub sample_period_ns: u64,
    /// Neighbours farther than this along x are ignored.
    pub max_range_m: f32,
}

impl Default for FrameBuilderConfig {
    fn default() -> Self {
        Self { history_len: 16, sample_period_ns: 200_000_000, max_range_m: NEIGHBOUR_RANGE_M }
    }
}

#[derive(Debug, Clone)]
struct Tick {
    timestamp_ns: u64,
    objects: Vec<TrackedObject>,
}

/// Why [`FrameBuilder::push_tick`] refused a tick; the builder is left as it was.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    #[error("tick at {timestamp_ns} ns is not after the last one ({last_ns} ns): push ticks in time order")]
    NotAfterLast { timestamp_ns: u64, last_ns: u64 },
    #[error("track id {id} appears twice in the tick at {timestamp_ns} ns")]
    DuplicateId { id: u64, timestamp_ns: u64 },
    #[error("object {index} of the tick at {timestamp_ns} ns has track id 0, which marks an empty slot")]
    ZeroId { index: usize, timestamp_ns: u64 },
}

/// Why [`FrameBuilder::build`] has no group for a target.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum TargetError {
    #[error("target {0} is not in the current tick")]
    NotSeen(u64),
    #[error(
        "target {0} has no velocity yet: of the ticks nearest each of the last {window} sample periods, only the newest shows it",
        window = kinematics::WINDOW
    )]
    NotConfirmed(u64),
}

/// Grid steps a builder can hold: the longest history and the estimator's window before it.
const GRID: usize = T_MAX + kinematics::WINDOW - 1;

/// Keeps the ticks of the last `history_len + kinematics::WINDOW - 1` sample periods (the
/// history plus the estimator's window before it) and builds vehicle groups for chosen targets.
/// The grid of a group ends at the newest tick and steps back one sample period at a time; each
/// grid step takes the tick nearest its time among those less than half a period from it (the
/// later one on a tie), so a tracker may tick at any rate, on or off the grid, and the positions
/// of a 10 or 25 Hz tracker are those a 5 Hz one would give.
#[derive(Debug, Clone)]
pub struct FrameBuilder {
    config: FrameBuilderConfig,
    ticks: VecDeque<Tick>,
    /// For each grid step back from the newest tick (0 is the newest), the index of its tick.
    grid: [Option<usize>; GRID],
    /// The objects of the newest tick that have a velocity there: the slot candidates.
    confirmed: Vec<TrackedObject>,
}

impl FrameBuilder {
    pub fn new(mut config: FrameBuilderConfig) -> Self {
        config.history_len = config.history_len.clamp(1, T_MAX);
        config.sample_period_ns = config.sample_period_ns.max(1);
        Self {
            config,
            ticks: VecDeque::with_capacity(Self::steps(&config)),
            grid: [None; GRID],
            confirmed: Vec::new(),
        }
    }

    /// Grid steps kept: the history and the `kinematics::WINDOW - 1` before its first step,
    /// whose positions the first step's velocity is estimated from.
    fn steps(config: &FrameBuilderConfig) -> usize {
        config.history_len + kinematics::WINDOW - 1
    }

    /// Adds the objects seen at one tick. Ticks must come in time order, each with distinct
    /// non-zero track ids; a refused tick changes nothing. Ticks older than the kept steps
    /// fall out.
    pub fn push_tick(&mut self, timestamp_ns: u64, objects: &[TrackedObject]) -> Result<(), FrameError> {
        if let Some(last) = self.ticks.back().filter(|last| timestamp_ns <= last.timestamp_ns) {
            return Err(FrameError::NotAfterLast { timestamp_ns, last_ns: last.timestamp_ns });
        }
        if let Some(index) = objects.iter().position(|o| o.id == 0) {
            return Err(FrameError::ZeroId { index, timestamp_ns });
        }
        let mut objects = objects.to_vec();
        objects.sort_unstable_by_key(|o| o.id);
        if let Some(w) = objects.windows(2).find(|w| w[0].id == w[1].id) {
            return Err(FrameError::DuplicateId { id: w[0].id, timestamp_ns });
        }
        self.ticks.push_back(Tick { timestamp_ns, objects });
        let steps = Self::steps(&self.config);
        while self.ticks.front().is_some_and(|t| self.step_of(t, timestamp_ns) >= steps) {
            self.ticks.pop_front();
        }
        self.place_on_grid();
        let newest = &self.ticks[self.ticks.len() - 1].objects;
        self.confirmed = newest.iter().filter(|o| self.velocity(o.id, 0).is_some()).copied().collect();
        Ok(())
    }

    /// The grid step of `tick` for a grid ending at `now`: k when `now - tick` lies in
    /// `[k - 1/2, k + 1/2)` sample periods.
    fn step_of(&self, tick: &Tick, now: u64) -> usize {
        let period = u128::from(self.config.sample_period_ns);
        let k = (2 * u128::from(now - tick.timestamp_ns) + period) / (2 * period);
        usize::try_from(k).unwrap_or(usize::MAX)
    }

    fn place_on_grid(&mut self) {
        self.grid = [None; GRID];
        let Some(now) = self.ticks.back().map(|t| t.timestamp_ns) else { return };
        for k in 0..Self::steps(&self.config) {
            self.grid[k] = self.nearest(k, now);
        }
    }

    /// The index of the tick nearest grid step `k` of a grid ending at `now`, among the ticks of
    /// that step; the later one on a tie. Binary searches, so that a push costs the same at any
    /// tracker rate (a scan of every tick held made a 10 kHz feed 14 times slower than real time).
    fn nearest(&self, k: usize, now: u64) -> Option<usize> {
        let at = k as u128 * u128::from(self.config.sample_period_ns);
        let back = |t: &Tick| u128::from(now - t.timestamp_ns);
        let in_step = |i: usize| self.ticks.get(i).is_some_and(|t| self.step_of(t, now) == k);
        // Ticks are oldest first: a step's ticks are contiguous, and `back` falls through them.
        let first_not_older = self.ticks.partition_point(|t| {
            let s = self.step_of(t, now);
            s > k || (s == k && back(t) > at)
        });
        let older = first_not_older.checked_sub(1).filter(|&i| in_step(i));
        let newer = Some(first_not_older).filter(|&i| in_step(i));
        match (older, newer) {
            (Some(o), Some(n)) if back(&self.ticks[o]) - at < at - back(&self.ticks[n]) => Some(o),
            (o, n) => n.or(o),
        }
    }

    /// History steps of a group built now (at most `history_len`): the grid steps from the
    /// oldest one held to the current one, a step without a tick included.
    pub fn len(&self) -> usize {
        let held = self.grid.iter().rposition(Option::is_some);
        held.map_or(0, |k| (k + 1).min(self.config.history_len))
    }

    pub fn is_empty(&self) -> bool {
        self.ticks.is_empty()
    }

    /// Whether every grid step of the history and of the estimator's window before it has a
    /// tick, so that every step of a group has the velocity the training data would have
    /// (`history_len + 4` steps).
    pub fn is_full(&self) -> bool {
        self.grid[..Self::steps(&self.config)].iter().all(Option::is_some)
    }

    pub fn clear(&mut self) {
        self.ticks.clear();
        self.grid = [None; GRID];
        self.confirmed.clear();
    }

    /// Track ids chosen for the 9 nodes at the current tick (0 for an empty slot).
    pub fn assign_slots(&self, target_id: u64) -> Result<[u64; N_NODES], TargetError> {
        let Some(target) = object(&self.confirmed, target_id) else {
            let seen = self.ticks.back().is_some_and(|t| object(&t.objects, target_id).is_some());
            return Err(if seen {
                TargetError::NotConfirmed(target_id)
            } else {
                TargetError::NotSeen(target_id)
            });
        };
        Ok(assign_slots(target, &self.confirmed, self.config.max_range_m))
    }

    /// The group of `target_id` over the history, oldest first, one step per sample period
    /// ending at the current tick; a grid step without a tick is absent, at its grid time.
    /// Steps where the target is missing stay absent (the daemon rejects such a group with a
    /// reason); a shorter history than the model's T is rejected too, so callers usually wait
    /// for [`FrameBuilder::is_full`].
    pub fn build(&self, target_id: u64, stream_id: u64, sequence: u64) -> Result<VehicleGroup, TargetError> {
        let node_ids = self.assign_slots(target_id)?;
        let now = self.ticks.back().map_or(0, |t| t.timestamp_ns);
        let steps = self.len();
        let mut group = VehicleGroup {
            stream_id,
            target_id,
            sequence,
            sample_period_ns: self.config.sample_period_ns,
            node_ids,
            n_steps: steps as u32,
            ..VehicleGroup::default()
        };
        for step in 0..steps {
            let k = steps - 1 - step;
            let Some(tick) = self.grid[k].map(|index| &self.ticks[index]) else {
                group.timestamps_ns[step] =
                    now.saturating_sub(self.config.sample_period_ns.saturating_mul(k as u64));
                continue;
            };
            group.timestamps_ns[step] = tick.timestamp_ns;
            for (node, &id) in node_ids.iter().enumerate().filter(|(_, &id)| id != 0) {
                let (Some(o), Some(velocity)) = (object(&tick.objects, id), self.velocity(id, k)) else {
                    continue;
                };
                group.states[step][node] =
                    VehicleState::new(o.position, velocity, o.length, o.width, o.class);
            }
        }
        Ok(group)
    }

    /// The velocity of object `id` at grid step `k`, estimated from its positions at that step
    /// and the older ones inside the estimator's window (`lanecast_vocab::kinematics`).
    fn velocity(&self, id: u64, k: usize) -> Option<[f32; 2]> {
        let points: Vec<(i64, [f32; 2])> = (k..(k + kinematics::WINDOW).min(GRID))
            .rev()
            .filter_map(|j| {
                let tick = &self.ticks[self.grid[j]?];
                Some((k as i64 - j as i64, object(&tick.objects, id)?.position))
            })
            .collect();
        kinematics::velocity_at(0, &points, self.config.sample_period_ns as f32 / 1e9)
    }
}

/// The object with track id `id` among `objects`, sorted by id.
fn object(objects: &[TrackedObject], id: u64) -> Option<&TrackedObject> {
    objects.binary_search_by_key(&id, |o| o.id).ok().map(|i| &objects[i])
}

/// Slot assignment at one tick: the neighbour rule of `lanecast_vocab::neighbours`, the same
/// one the training samples are made with, keyed (and tie-broken) by track id.
pub fn assign_slots(target: &TrackedObject, objects: &[TrackedObject], max_range_m: f32) -> [u64; N_NODES] {
    // A lane too far from the target's for an i32 offset is no neighbour lane.
    let candidates: Vec<Candidate<u64>> = objects
        .iter()
        .filter(|o| o.id != target.id && o.id != 0)
        .filter_map(|o| {
            Some(Candidate {
                key: o.id,
                lane_offset: o.lane.checked_sub(target.lane)?,
                dx: o.position[0] - target.position[0],
                length: o.length,
            })
        })
        .collect();
    let mut ids = neighbours::assign_slots(target.length, &candidates, max_range_m).map(|k| k.unwrap_or(0));
    ids[slot::TARGET] = target.id;
    ids
}

#[cfg(test)]
mod tests {
    use super::*;

    fn push(fb: &mut FrameBuilder, timestamp_ns: u64, objects: &[TrackedObject]) {
        fb.push_tick(timestamp_ns, objects).expect("a tick in order with distinct ids");
    }

    fn car(id: u64, x: f32, lane: i32) -> TrackedObject {
        TrackedObject {
            id,
            position: [x, -3.5 * lane as f32],
            length: 4.5,
            width: 1.8,
            class: VehicleClass::Car,
            lane,
        }
    }

    #[test]
    fn slots_follow_lane_and_longitudinal_order() {
        let t = car(1, 100.0, 1);
        let objects = [
            t,
            car(2, 130.0, 1),  // preceding (nearest ahead in own lane)
            car(3, 160.0, 1),  // farther ahead: not chosen
            car(4, 80.0, 1),   // following
            car(5, 101.0, 0),  // left, overlapping
            car(6, 120.0, 0),  // left-preceding
            car(7, 70.0, 0),   // left-following
            car(8, 98.0, 2),   // right, overlapping
            car(9, 115.0, 2),  // right-preceding
            car(10, 60.0, 2),  // right-following
            car(11, 50.0, 2),  // farther behind: not chosen
            car(12, 100.0, 3), // two lanes away: ignored
        ];
        let ids = assign_slots(&t, &objects, 100.0);
        assert_eq!(ids, [1, 6, 2, 9, 5, 8, 7, 4, 10]);
        // Vehicle 13 instead of 8: 6 m ahead, boxes 1.5 m apart, still alongside.
        let mut shifted: Vec<_> = objects.iter().copied().filter(|o| o.id != 8).collect();
        shifted.push(car(13, 106.0, 2));
        assert_eq!(assign_slots(&t, &shifted, 100.0)[slot::RIGHT], 13);
        // The same x in the own lane counts as following.
        assert_eq!(assign_slots(&t, &[t, car(14, 100.0, 1)], 100.0)[slot::FOLLOWING], 14);
    }

    #[test]
    fn empty_slots_and_range() {
        let t = car(1, 0.0, 0);
        let ids = assign_slots(&t, &[t, car(2, 150.0, 0), car(3, -20.0, 1)], 100.0);
        assert_eq!(ids, [1, 0, 0, 0, 0, 0, 0, 0, 3]);
    }

    #[test]
    fn ring_buffer_keeps_last_ticks_oldest_first() {
        let mut fb = FrameBuilder::new(FrameBuilderConfig { history_len: 3, ..Default::default() });
        for k in 0..7u64 {
            let x = 6.0 * k as f32 - 12.0;
            push(&mut fb, 1_000 + k * 200_000_000, &[car(1, x, 0), car(2, x + 20.0, 0)]);
            assert_eq!(fb.is_full(), k == 6, "the history and the estimator's window");
        }
        let g = fb.build(1, 7, 42).expect("target present");
        assert_eq!((g.n_steps, g.stream_id, g.target_id, g.sequence), (3, 7, 1, 42));
        assert_eq!(
            &g.timestamps_ns[..3],
            &[1_000 + 800_000_000, 1_000 + 1_000_000_000, 1_000 + 1_200_000_000]
        );
        assert_eq!(g.states[0][0].position[0], 12.0);
        assert_eq!(g.states[2][0].position[0], 24.0);
        assert_eq!(g.states[2][slot::PRECEDING].position[0], 44.0);
        assert_eq!(g.node_ids[slot::PRECEDING], 2);
        assert!(!g.states[0][slot::FOLLOWING].is_present());
        // 6 m per 200 ms tick: the estimated velocity, not a tracker's.
        let v = g.states[2][0].velocity;
        assert!((v[0] - 30.0).abs() < 1e-3 && v[1].abs() < 1e-3, "{v:?}");
    }

    #[test]
    fn objects_seen_once_are_not_confirmed() {
        let mut fb = FrameBuilder::new(FrameBuilderConfig { history_len: 2, ..Default::default() });
        push(&mut fb, 0, &[car(1, 0.0, 0)]);
        assert_eq!(fb.build(1, 0, 0), Err(TargetError::NotConfirmed(1)), "one observation: no velocity");
        // Vehicle 2 appears at the current tick: seen once, so it fills no slot yet.
        push(&mut fb, 200_000_000, &[car(1, 6.0, 0), car(2, 30.0, 0)]);
        let g = fb.build(1, 0, 0).expect("target confirmed at the second tick");
        assert_eq!(g.node_ids[slot::PRECEDING], 0);
        assert!(!g.states[0][0].is_present(), "the target's first tick has no velocity");
        assert!(g.states[1][0].is_present());
        // A skipped tick (400 ms later) is a missing step, not a 200 ms step.
        push(&mut fb, 600_000_000, &[car(1, 18.0, 0), car(2, 42.0, 0)]);
        let g = fb.build(1, 0, 0).expect("target");
        assert_eq!(&g.timestamps_ns[..2], &[400_000_000, 600_000_000]);
        assert!(!g.states[0][0].is_present(), "nothing was seen at 400 ms");
        assert_eq!(g.node_ids[slot::PRECEDING], 2);
        let v = g.states[1][0].velocity;
        assert!((v[0] - 30.0).abs() < 1e-3, "{v:?}");
        let v = g.states[1][slot::PRECEDING].velocity;
        assert!((v[0] - 30.0).abs() < 1e-3, "{v:?}");
    }

    #[test]
    fn slot_history_follows_the_current_holder() {
        let mut fb = FrameBuilder::new(FrameBuilderConfig { history_len: 2, ..Default::default() });
        // At ticks 0 and 1 only vehicle 3 is ahead; at tick 2 vehicle 2 cuts in between.
        push(&mut fb, 0, &[car(1, -6.0, 0), car(3, 34.0, 0), car(2, 14.0, 1)]);
        push(&mut fb, 200_000_000, &[car(1, 0.0, 0), car(3, 40.0, 0), car(2, 20.0, 1)]);
        push(&mut fb, 400_000_000, &[car(1, 6.0, 0), car(3, 46.0, 0), car(2, 26.0, 0)]);
        let g = fb.build(1, 0, 0).expect("target present");
        assert_eq!(g.node_ids[slot::PRECEDING], 2);
        // The preceding slot's history is vehicle 2's, from when it was still in the right lane.
        assert_eq!(g.states[0][slot::PRECEDING].position, [20.0, -3.5]);
        assert_eq!(fb.build(99, 0, 0), Err(TargetError::NotSeen(99)));
    }

    #[test]
    fn ticks_sit_on_the_grid_of_their_timestamps() {
        let mut fb = FrameBuilder::new(FrameBuilderConfig { history_len: 4, ..Default::default() });
        // Every other step seen (a 2.5 Hz tracker): the history still spans 4 x 200 ms.
        for k in 0..6u64 {
            push(&mut fb, k * 400_000_000, &[car(1, 12.0 * k as f32, 0)]);
        }
        assert!(!fb.is_full());
        let g = fb.build(1, 0, 0).expect("target");
        assert_eq!(&g.timestamps_ns[..4], &[1_400_000_000, 1_600_000_000, 1_800_000_000, 2_000_000_000]);
        let present: Vec<bool> = (0..4).map(|s| g.states[s][0].is_present()).collect();
        assert_eq!(present, [false, true, false, true]);
        assert_eq!(g.states[3][0].position[0], 60.0);
        assert!((g.states[3][0].velocity[0] - 30.0).abs() < 1e-3);

        // Jitter of up to 40 ms keeps each tick on its step; a tick 50 ms after the last ends
        // the grid, and the one before it is passed over.
        let mut fb = FrameBuilder::new(FrameBuilderConfig { history_len: 3, ..Default::default() });
        for (k, jitter) in [0i64, 40, -40, 30, -20, 40, 0].into_iter().enumerate() {
            let t = (k as i64 * 200 + jitter) as u64 * 1_000_000;
            push(&mut fb, t, &[car(1, 6.0 * k as f32, 0)]);
        }
        assert!(fb.is_full());
        push(&mut fb, 1_250_000_000, &[car(1, 99.0, 0)]);
        let g = fb.build(1, 0, 0).expect("target");
        assert_eq!(&g.timestamps_ns[..3], &[780_000_000, 1_040_000_000, 1_250_000_000]);
        assert_eq!(g.states[2][0].position[0], 99.0);
    }

    /// A car at 30 m/s seen by a tracker ticking every `period_ms`, `jitter_ms` off its grid.
    fn tracked(period_ms: u64, jitter_ms: impl Fn(u64) -> i64, seconds: u64) -> FrameBuilder {
        let mut fb = FrameBuilder::new(FrameBuilderConfig::default());
        for k in 0..=seconds * 1000 / period_ms {
            let t_ms = (k * period_ms) as i64 + jitter_ms(k);
            push(&mut fb, t_ms as u64 * 1_000_000, &[car(1, 0.03 * t_ms as f32, 0)]);
        }
        fb
    }

    /// A tracker faster than the model's 5 Hz (NGSIM's 10 Hz, a camera's 25 Hz) gives the
    /// positions a 5 Hz one would, at whole sample periods back from the newest tick: 25 Hz ticks
    /// once replaced each other and no group was built, and at 10 Hz every step was 0.1 s late.
    #[test]
    fn fast_trackers_give_the_groups_of_the_model_rate() {
        let at_5_hz = tracked(200, |_| 0, 5).build(1, 0, 0).expect("target");
        for hz in [10, 20, 25, 50, 1000] {
            let fb = tracked(1000 / hz, |_| 0, 5);
            assert!(fb.is_full(), "{hz} Hz");
            let g = fb.build(1, 0, 0).expect("target");
            assert_eq!(g.timestamps_ns, at_5_hz.timestamps_ns, "{hz} Hz");
            for step in 0..16 {
                let (s, want) = (g.states[step][0], at_5_hz.states[step][0]);
                assert!((s.position[0] - want.position[0]).abs() < 1e-4, "{hz} Hz, step {step}");
                assert!((s.velocity[0] - 30.0).abs() < 1e-3, "{hz} Hz, step {step}: {:?}", s.velocity);
            }
        }
    }

    /// Each grid step takes the tick nearest its time, so a 5 Hz tracker 60 ms late at one
    /// step and 60 ms early at the next keeps both: the late tick once gave way to the early one.
    #[test]
    fn jittered_ticks_each_keep_their_step() {
        let fb = tracked(200, |k| [0, 0, 60, -60][k as usize % 4], 5);
        assert!(fb.is_full());
        let g = fb.build(1, 0, 0).expect("target");
        assert!((0..16).all(|step| g.states[step][0].is_present()));
        assert_eq!(g.timestamps_ns[13] - g.timestamps_ns[12], 80_000_000, "the 60 ms late and early ticks");
    }

    /// A lane far from the target's (a tracker's "unknown" marker) is no neighbour lane: the
    /// lane offset once overflowed and panicked.
    #[test]
    fn far_lanes_are_no_neighbours() {
        for (target_lane, far) in [(1, i32::MIN), (0, i32::MIN), (-1, i32::MAX)] {
            let t = car(1, 0.0, target_lane);
            let ids = assign_slots(&t, &[t, TrackedObject { lane: far, ..car(2, 10.0, 0) }], 100.0);
            assert_eq!(ids, [1, 0, 0, 0, 0, 0, 0, 0, 0], "lanes {target_lane} and {far}");
        }
    }

    #[test]
    fn ticks_out_of_order_or_with_bad_ids_are_refused() {
        let mut fb = FrameBuilder::new(FrameBuilderConfig::default());
        push(&mut fb, 1_000, &[car(1, 0.0, 0)]);
        let refused = [
            (1_000, vec![car(1, 0.0, 0)], FrameError::NotAfterLast { timestamp_ns: 1_000, last_ns: 1_000 }),
            (999, vec![car(1, 0.0, 0)], FrameError::NotAfterLast { timestamp_ns: 999, last_ns: 1_000 }),
            (
                200_001_000,
                vec![car(2, 20.0, 0), car(1, 6.0, 0), car(2, -20.0, 0)],
                FrameError::DuplicateId { id: 2, timestamp_ns: 200_001_000 },
            ),
            (
                200_001_000,
                vec![car(1, 6.0, 0), car(0, 26.0, 0)],
                FrameError::ZeroId { index: 1, timestamp_ns: 200_001_000 },
            ),
        ];
        for (t, objects, want) in refused {
            assert_eq!(fb.push_tick(t, &objects), Err(want));
        }
        push(&mut fb, 200_001_000, &[car(1, 6.0, 0)]);
        let g = fb.build(1, 0, 0).expect("the refused ticks changed nothing");
        assert_eq!((g.n_steps, g.timestamps_ns[0]), (2, 1_000));
    }
}
