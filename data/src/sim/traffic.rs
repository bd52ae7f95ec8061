//! One carriageway: vehicles, per-lane order, car following, lane changes, lateral motion,
//! in- and outflow.
//!
//! Lateral motion: a vehicle keeps near its own spot in the lane (`lane_offset`) and wanders
//! around it (an Ornstein-Uhlenbeck process, [`WANDER_TAU_S`]); a lane change moves the lane
//! position along a minimum-jerk (quintic) profile over the driver's duration, so the lateral
//! velocity is bell-shaped and peaks at `1.875 * lane width / duration`. Lanes that end (an
//! on-ramp's acceleration lane, a dropped lane) make their vehicles change with growing
//! urgency and act as a wall for car following.

use rand::rngs::StdRng;
use rand::Rng;
use rand_distr::{Distribution, Exp, StandardNormal};

use super::driver::{Driver, Following, Population, VehicleSpec};
use super::idm::{follow, follow_acc, free, MAX_BRAKE};
use super::krauss;
use super::mobil::{evaluate, Change, MobilParams};
use super::road::Road;
use crate::track::VehicleClass;

/// Seconds between two MOBIL decisions of one driver.
const DECISION_PERIOD_S: f32 = 1.0;
/// No new discretionary lane change this long after one ended, s.
const COOLDOWN_S: f32 = 4.0;
/// Speed of vehicles entering from the on-ramp, m/s.
const RAMP_SPEED: f32 = 22.0;
/// A dropped lane's vehicles change with urgency within this distance of its end, m.
const DROP_URGENT_M: f32 = 500.0;
/// Correlation time of the lateral wander, s.
pub const WANDER_TAU_S: f32 = 4.0;
/// Mandatory changes (merges) take this share of the driver's usual duration.
const MANDATORY_DURATION: f32 = 0.75;

/// A simulated vehicle.
#[derive(Debug, Clone)]
pub struct Vehicle {
    pub spec: VehicleSpec,
    /// Centre along the road, m.
    pub s: f32,
    pub v: f32,
    pub a: f32,
    /// Lane followed for car following (the target lane during a change).
    pub lane: usize,
    /// Lane being left during a change.
    pub from_lane: Option<usize>,
    /// Lateral position of the lane track in lanes from the left (fractional during a change).
    pub lat: f32,
    /// Lateral offset from the lane track (own spot plus wander), m, positive to the right.
    pub offset: f32,
    progress: f32,
    /// Duration of the change under way, s.
    change_s: f32,
    noise: f32,
    since_change: f32,
    /// The lane the driver would change to and for how many decisions in a row.
    desire: (usize, u8),
    phase: u32,
    /// Unique per carriageway and run, in order of entry.
    pub uid: u64,
}

impl Vehicle {
    /// Lateral position in lanes from the left, wander included.
    pub fn lateral(&self, lane_width: f32) -> f32 {
        self.lat + self.offset / lane_width
    }
}

/// Traffic demand of one carriageway.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Demand {
    /// Vehicles per hour per main lane.
    pub flow: f32,
    /// Vehicles per hour entering from the on-ramp.
    pub ramp_flow: f32,
    pub truck_share: f32,
}

/// Poisson arrivals of one lane's entry: vehicles waiting to enter.
#[derive(Debug, Clone, Copy, Default)]
struct Arrival {
    next: f64,
    pending: u32,
    spec: Option<VehicleSpec>,
}

/// The vehicles of one carriageway.
#[derive(Debug)]
pub struct Traffic {
    pub road: Road,
    pub vehicles: Vec<Vehicle>,
    demand: Demand,
    population: Population,
    lanes: Vec<Vec<usize>>,
    arrivals: Vec<Arrival>,
    mobil: MobilParams,
    step_count: u32,
    entered: u64,
    /// Times the anti-overlap guard had to act (should stay 0).
    pub guard_hits: u64,
}

impl Traffic {
    pub fn new(road: Road, demand: Demand, population: Population, rng: &mut StdRng) -> Self {
        let mobil = MobilParams {
            threshold: population.lane_change_threshold,
            keep_right_bias: population.keep_right,
            ..MobilParams::default()
        };
        let mut t = Self {
            road,
            vehicles: Vec::new(),
            demand,
            population,
            lanes: vec![Vec::new(); road.all_lanes()],
            arrivals: vec![Arrival::default(); road.all_lanes()],
            mobil,
            step_count: 0,
            entered: 0,
            guard_hits: 0,
        };
        for lane in 0..road.all_lanes() {
            t.arrivals[lane].next = t.inter_arrival(lane, rng);
        }
        t
    }

    /// Advances by `dt` seconds at simulation time `time`.
    pub fn step(&mut self, time: f64, dt: f32, rng: &mut StdRng) {
        self.rebuild_lanes();
        self.guard();
        let n = self.vehicles.len();
        let accel: Vec<f32> =
            (0..n).map(|i| self.acceleration(i, self.vehicles[i].spec.driver.following)).collect();
        // Lane changes are judged by IDM accelerations whatever model a driver follows: the
        // Krauß model's near bang-bang accelerations would make every small advantage look
        // large to MOBIL and double the lane-change rate.
        let judged: Vec<f32> = (0..n)
            .map(|i| match self.vehicles[i].spec.driver.following {
                Following::Acc => accel[i],
                Following::Krauss => self.acceleration(i, Following::Acc),
            })
            .collect();
        let period = (DECISION_PERIOD_S / dt).round().max(1.0) as u32;
        for i in 0..n {
            let due = (self.step_count + self.vehicles[i].phase).is_multiple_of(period);
            if due {
                self.consider_lane_change(i, &judged);
            }
        }
        let room: Vec<f32> = (0..self.vehicles.len()).map(|i| self.room(i)).collect();
        for (i, a) in accel.into_iter().enumerate() {
            self.integrate(i, a, room[i], dt, rng);
        }
        self.vehicles.retain(|v| v.s < self.road.length);
        self.spawn(time, rng);
        self.step_count += 1;
    }

    fn rebuild_lanes(&mut self) {
        for l in &mut self.lanes {
            l.clear();
        }
        for (i, v) in self.vehicles.iter().enumerate() {
            self.lanes[v.lane].push(i);
            if let Some(f) = v.from_lane {
                self.lanes[f].push(i);
            }
        }
        let vs = &self.vehicles;
        for l in &mut self.lanes {
            l.sort_by(|&a, &b| vs[a].s.total_cmp(&vs[b].s).then(a.cmp(&b)));
        }
    }

    /// Keeps boxes apart if integration ever lets a follower reach its leader.
    fn guard(&mut self) {
        for lane in 0..self.lanes.len() {
            for k in (1..self.lanes[lane].len()).rev() {
                let (f, l) = (self.lanes[lane][k - 1], self.lanes[lane][k]);
                let limit = self.vehicles[l].s
                    - (self.vehicles[l].spec.length + self.vehicles[f].spec.length) / 2.0
                    - 0.5;
                if self.vehicles[f].s > limit {
                    if std::env::var_os("LC_GUARD_DEBUG").is_some() {
                        let (a, b) = (&self.vehicles[f], &self.vehicles[l]);
                        eprintln!("guard lane {lane}: f lane {} from {:?} v {:.1} a {:.2} s {:.1} | l lane {} from {:?} v {:.1} a {:.2} s {:.1} prog {:.2} urg {}", a.lane, a.from_lane, a.v, a.a, a.s, b.lane, b.from_lane, b.v, b.a, b.s, b.progress, self.urgency(b));
                    }
                    self.guard_hits += 1;
                    self.vehicles[f].s = limit;
                    self.vehicles[f].v = self.vehicles[f].v.min(self.vehicles[l].v);
                }
            }
        }
    }

    /// Nearest vehicle ahead of `s` in `lane`, and nearest at or behind it (excluding `me`).
    fn neighbours(&self, lane: usize, s: f32, me: usize) -> (Option<usize>, Option<usize>) {
        let list = &self.lanes[lane];
        let split = list.partition_point(|&j| self.vehicles[j].s <= s);
        let ahead = list[split..].iter().copied().find(|&j| j != me);
        let behind = list[..split].iter().rev().copied().find(|&j| j != me);
        (ahead, behind)
    }

    fn gap(&self, follower: usize, leader: usize) -> f32 {
        let (f, l) = (&self.vehicles[follower], &self.vehicles[leader]);
        l.s - f.s - (l.spec.length + f.spec.length) / 2.0
    }

    /// Car-following acceleration of `i` behind `leader` (or free) in `lane`, whose end is a
    /// wall.
    fn accel_behind(&self, i: usize, leader: Option<usize>, lane: usize, model: Following) -> f32 {
        let me = &self.vehicles[i];
        let judged_as_idm;
        let mut d = &me.spec.driver;
        if model == Following::Acc && d.following == Following::Krauss {
            // Judged with the acceleration an IDM driver of this population would have: a
            // Krauß driver's higher `a_max` would scale every MOBIL gain with it.
            let scale = self.population.a_max / self.population.krauss_a_max.max(0.1);
            judged_as_idm = Driver { a_max: d.a_max * scale, ..*d };
            d = &judged_as_idm;
        }
        let mut a = match (leader, model) {
            (Some(l), Following::Acc) => {
                let leader = &self.vehicles[l];
                follow_acc(d, me.v, self.gap(i, l), leader.v, leader.a)
            }
            (Some(l), Following::Krauss) => krauss::follow(d, me.v, self.gap(i, l), self.vehicles[l].v),
            (None, Following::Acc) => free(d, me.v),
            (None, Following::Krauss) => krauss::free(d, me.v),
        };
        if let Some(end) = self.road.lane_end(lane).filter(|end| *end > me.s) {
            // Drivers keep their speed and brake late for the end of their lane.
            let late = Driver { time_gap: 0.2, b_comf: 3.0, s0: 1.0, ..*d };
            let wall = end - me.s - me.spec.length / 2.0;
            a = a.min(follow(&late, me.v, wall, me.v));
        }
        a
    }

    /// How urgently `v` must leave its lane (0 when it need not), m/s^2 of MOBIL incentive.
    fn urgency(&self, v: &Vehicle) -> f32 {
        let Some(end) = self.road.lane_end(v.lane) else { return 0.0 };
        let zone = match self.road.ramp {
            Some((start, stop)) if Some(v.lane) == self.road.ramp_lane() => stop - start,
            _ => DROP_URGENT_M,
        };
        let left = end - v.s;
        if left > zone {
            return 0.0;
        }
        2.0 + 3.0 * (1.0 - left / zone).clamp(0.0, 1.0)
    }

    /// The gap to the leader over the driver's desired gap, in 0..=1: a driver close behind
    /// another does not let the acceleration noise push them closer still.
    fn room(&self, i: usize) -> f32 {
        let me = &self.vehicles[i];
        let d = &me.spec.driver;
        self.neighbours(me.lane, me.s, i)
            .0
            .map_or(1.0, |l| (self.gap(i, l) / (d.s0 + me.v * d.time_gap).max(0.1)).clamp(0.0, 1.0))
    }

    fn acceleration(&self, i: usize, model: Following) -> f32 {
        let me = &self.vehicles[i];
        let mut a = self.accel_behind(i, self.neighbours(me.lane, me.s, i).0, me.lane, model);
        if let Some(from) = me.from_lane {
            let leader = self.neighbours(from, me.s, i).0;
            a = a.min(self.accel_behind(i, leader, usize::MAX, model));
        } else if me.lane > 0 && self.urgency(me) > 0.0 {
            // Merging drivers match the speed of the lane they are about to enter.
            let leader = self.neighbours(me.lane - 1, me.s, i).0;
            a = a.min(self.accel_behind(i, leader, usize::MAX, model));
        }
        a
    }

    /// Whether `v` may change into `lane` now.
    fn lane_allowed(&self, v: &Vehicle, lane: usize) -> bool {
        let trucks_banned = v.spec.class == VehicleClass::Truck && self.road.lanes >= 3;
        let ending_soon = self.road.lane_end(lane).is_some_and(|end| end - v.s < DROP_URGENT_M);
        lane < self.road.lanes
            && !(trucks_banned && lane == 0)
            && !ending_soon
            && self.road.lane_exists(lane, v.s + v.spec.length)
    }

    fn consider_lane_change(&mut self, i: usize, accel: &[f32]) {
        let me = &self.vehicles[i];
        let urgency = self.urgency(me);
        if me.from_lane.is_some() || (me.since_change < COOLDOWN_S && urgency == 0.0) {
            return;
        }
        let lane = me.lane;
        let mut targets = Vec::with_capacity(2);
        if lane > 0 && self.lane_allowed(me, lane - 1) {
            targets.push(lane - 1);
        }
        if lane + 1 < self.road.all_lanes() && self.lane_allowed(me, lane + 1) {
            targets.push(lane + 1);
        }
        let best = targets
            .into_iter()
            .filter_map(|t| self.change_incentive(i, t, accel, urgency).map(|g| (g, t)))
            .max_by(|a, b| a.0.total_cmp(&b.0));
        let v = &mut self.vehicles[i];
        match best {
            Some((_, target)) => {
                v.desire =
                    if v.desire.0 == target { (target, v.desire.1.saturating_add(1)) } else { (target, 1) };
                if urgency > 0.0 || v.desire.1 >= v.spec.driver.patience {
                    v.desire = (usize::MAX, 0);
                    self.commit_change(i, target, urgency > 0.0);
                }
            }
            None => v.desire = (usize::MAX, 0),
        }
    }

    fn change_incentive(&self, i: usize, target: usize, accel: &[f32], urgency: f32) -> Option<f32> {
        let me = &self.vehicles[i];
        let (new_leader, new_follower) = self.neighbours(target, me.s, i);
        let (old_leader, old_follower) = self.neighbours(me.lane, me.s, i);
        let follower_accel = |f: Option<usize>, leader: Option<usize>, lane: usize| {
            f.map_or(0.0, |f| self.accel_behind(f, leader, lane, Following::Acc))
        };
        // Only a change away from the ending lane (to the left) is urgent.
        let urgency = if target < me.lane { urgency } else { 0.0 };
        let change = Change {
            to_left: target < me.lane,
            own_now: accel[i],
            own_after: self.accel_behind(i, new_leader, target, Following::Acc),
            new_follower_now: new_follower.map_or(0.0, |f| accel[f]),
            new_follower_after: follower_accel(new_follower, Some(i), target),
            old_follower_now: old_follower.map_or(0.0, |f| accel[f]),
            old_follower_after: follower_accel(old_follower, old_leader, me.lane),
            gap_front: new_leader.map_or(f32::INFINITY, |l| self.gap(i, l)),
            gap_back: new_follower.map_or(f32::INFINITY, |f| self.gap(f, i)),
            closing_front: new_leader.map_or(0.0, |l| me.v - self.vehicles[l].v),
            closing_back: new_follower.map_or(0.0, |f| self.vehicles[f].v - me.v),
            urgency,
        };
        evaluate(&change, me.spec.driver.politeness, &self.mobil)
    }

    fn commit_change(&mut self, i: usize, target: usize, mandatory: bool) {
        let v = &mut self.vehicles[i];
        v.from_lane = Some(v.lane);
        v.lane = target;
        v.progress = 0.0;
        v.change_s = v.spec.driver.lane_change_s * if mandatory { MANDATORY_DURATION } else { 1.0 };
        let s = v.s;
        let list = &mut self.lanes[target];
        let vs = &self.vehicles;
        let at = list.partition_point(|&j| vs[j].s < s || (vs[j].s == s && j < i));
        list.insert(at, i);
    }

    fn integrate(&mut self, i: usize, a: f32, room: f32, dt: f32, rng: &mut StdRng) {
        let v = &mut self.vehicles[i];
        let rho = (-dt).exp();
        let n: f32 = StandardNormal.sample(rng);
        v.noise = rho * v.noise + (1.0 - rho * rho).sqrt() * v.spec.driver.noise * n;
        let noise = if v.noise > 0.0 { v.noise * room * room } else { v.noise };
        let a = (a + noise).clamp(-MAX_BRAKE, v.spec.driver.a_max.max(a));
        let speed = (v.v + a * dt).max(0.0);
        v.s += if speed > 0.0 { v.v * dt + 0.5 * a * dt * dt } else { 0.5 * v.v * v.v / (-a).max(1e-3) }
            .max(0.0);
        v.a = if speed > 0.0 { a } else { -v.v / dt };
        v.v = speed;
        v.since_change += dt;
        // Lateral wander around the driver's spot in the lane (exact OU update).
        let d = &v.spec.driver;
        let w_rho = (-dt / WANDER_TAU_S).exp();
        let w: f32 = StandardNormal.sample(rng);
        let wander = v.offset - d.lane_offset;
        v.offset = d.lane_offset + w_rho * wander + (1.0 - w_rho * w_rho).sqrt() * d.wander * w;
        if let Some(from) = v.from_lane {
            v.progress = (v.progress + dt / v.change_s).min(1.0);
            let (p, delta) = (v.progress, v.lane as f32 - from as f32);
            v.lat = from as f32 + delta * p * p * p * (10.0 - 15.0 * p + 6.0 * p * p);
            if v.progress >= 1.0 {
                v.from_lane = None;
                v.lat = v.lane as f32;
                v.since_change = 0.0;
            }
        }
    }

    fn inter_arrival(&self, lane: usize, rng: &mut StdRng) -> f64 {
        let per_hour =
            if Some(lane) == self.road.ramp_lane() { self.demand.ramp_flow } else { self.demand.flow };
        let rate = f64::from(per_hour.max(1e-3)) / 3600.0;
        Exp::new(rate).map_or(f64::INFINITY, |e| e.sample(rng))
    }

    fn spawn(&mut self, time: f64, rng: &mut StdRng) {
        for lane in 0..self.road.all_lanes() {
            while self.arrivals[lane].next <= time {
                self.arrivals[lane].pending = (self.arrivals[lane].pending + 1).min(50);
                self.arrivals[lane].next += self.inter_arrival(lane, rng);
            }
            if self.arrivals[lane].pending == 0 {
                continue;
            }
            // The waiting vehicle keeps its draw, so long trucks are not filtered out.
            let spec = match self.arrivals[lane].spec {
                Some(spec) => spec,
                None => {
                    let trucks_here = lane > 0 || self.road.lanes <= 2;
                    let class = self.population.class(rng, self.demand.truck_share, trucks_here);
                    self.population.vehicle(rng, class)
                }
            };
            if self.try_insert(lane, spec, rng) {
                self.arrivals[lane].pending -= 1;
                self.arrivals[lane].spec = None;
            } else {
                self.arrivals[lane].spec = Some(spec);
            }
        }
    }

    fn try_insert(&mut self, lane: usize, spec: VehicleSpec, rng: &mut StdRng) -> bool {
        let s = self.road.lane_start(lane) + spec.length / 2.0;
        let last = self
            .vehicles
            .iter()
            .filter(|v| v.lane == lane || v.from_lane == Some(lane))
            .min_by(|a, b| a.s.total_cmp(&b.s));
        let start_v = if Some(lane) == self.road.ramp_lane() { RAMP_SPEED } else { spec.driver.v0 };
        // Wait for a gap that allows at least the leader's speed: greedy slow insertions
        // would jam the entrance and cap the inflow far below the demand.
        let needed = last.map_or(3.0, |l| (0.9 * l.v.min(start_v)).max(3.0));
        let v = match last {
            None => start_v,
            Some(l) => {
                let gap = l.s - s - (l.spec.length + spec.length) / 2.0;
                let room = (gap - spec.driver.s0).max(0.0);
                let fit = room / (0.7 * spec.driver.time_gap);
                // Enter as fast as the gap allows, but no faster than comfortable braking can
                // bring down to the leader's speed (a queue may reach back to the entrance).
                let stoppable = l.v + (2.0 * spec.driver.b_comf * room).sqrt();
                start_v.min(fit).min(stoppable)
            }
        };
        if v < needed {
            return false;
        }
        let phase = rng.random_range(0..1000);
        let offset = spec.driver.lane_offset;
        self.vehicles.push(Vehicle {
            spec,
            s,
            v,
            a: 0.0,
            lane,
            from_lane: None,
            lat: lane as f32,
            offset,
            progress: 0.0,
            change_s: spec.driver.lane_change_s,
            noise: 0.0,
            since_change: COOLDOWN_S,
            desire: (usize::MAX, 0),
            phase,
            uid: self.entered,
        });
        self.entered += 1;
        true
    }
}
