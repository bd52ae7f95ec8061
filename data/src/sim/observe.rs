//! The sensor over the observed section: a tracker's errors, highD rows with neighbours,
//! per-vehicle logs.
//!
//! A [`Sensor`] models what a real tracker does to the true motion: a slowly varying position
//! error (box fit bias, an Ornstein-Uhlenbeck process), frame-to-frame jitter, rare outliers,
//! dropouts (frames where a vehicle is not reported), id switches (the tracker loses a vehicle
//! and reports it under a new id), and a lane assignment with hysteresis on the measured
//! lateral position. Each id becomes its own highD vehicle.

use std::collections::BTreeMap;

use rand::rngs::StdRng;
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

use super::road::{Direction, Road};
use super::traffic::{Traffic, Vehicle};
use crate::track::VehicleClass;
use lanecast_vocab::neighbours::{assign_slots, Candidate};
use lanecast_vocab::slot;

/// highD's neighbour columns in file order, as slots.
pub const NEIGHBOUR_SLOTS: [usize; 8] = [
    slot::PRECEDING,
    slot::FOLLOWING,
    slot::LEFT_PRECEDING,
    slot::LEFT,
    slot::LEFT_FOLLOWING,
    slot::RIGHT_PRECEDING,
    slot::RIGHT,
    slot::RIGHT_FOLLOWING,
];

/// One row of `NN_tracks.csv`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Row {
    pub frame: u32,
    pub id: u32,
    /// x, y, width, height, xVelocity, yVelocity, xAcceleration, yAcceleration,
    /// frontSightDistance, backSightDistance, dhw, thw, ttc, precedingXVelocity.
    pub values: [f32; 14],
    /// precedingId .. rightFollowingId, 0 = none.
    pub neighbours: [u32; 8],
    pub lane_id: i32,
}

/// Everything recorded about one id.
#[derive(Debug, Clone)]
pub struct VehicleLog {
    pub id: u32,
    pub class: VehicleClass,
    pub direction: Direction,
    pub length: f32,
    pub width: f32,
    pub rows: Vec<Row>,
}

/// A tracker's errors. Rates are per frame of the 25 Hz recording unless named otherwise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sensor {
    /// Slowly varying position error, standard deviation (longitudinal, lateral), m.
    pub bias: (f32, f32),
    /// Correlation time of the slow error, s.
    pub bias_tau_s: f32,
    /// Independent frame-to-frame jitter, standard deviation (longitudinal, lateral), m.
    pub jitter: (f32, f32),
    /// Share of frames with an outlier, and its size (standard deviation), m.
    pub outliers: (f32, f32),
    /// Dropouts per vehicle-second, and their mean length, s.
    pub dropouts: (f32, f32),
    /// Id switches per vehicle-minute.
    pub id_switches_per_min: f32,
    /// The lane assignment changes only once the measured centre is this far past a marking, m.
    pub lane_hysteresis: f32,
}

impl Sensor {
    /// A drone camera as in highD (its paper states position errors typically below 10 cm).
    pub fn drone() -> Self {
        Self {
            bias: (0.05, 0.03),
            bias_tau_s: 2.0,
            jitter: (0.02, 0.015),
            outliers: (0.0, 0.0),
            dropouts: (0.0, 0.0),
            id_switches_per_min: 0.0,
            lane_hysteresis: 0.05,
        }
    }

    /// Video from a high building as in NGSIM (no accuracy assessment was published; the data
    /// has gaps and its raw positions are far noisier than highD's).
    pub fn ngsim() -> Self {
        Self {
            bias: (0.45, 0.18),
            bias_tau_s: 1.5,
            jitter: (0.12, 0.06),
            outliers: (0.002, 1.0),
            dropouts: (0.01, 0.4),
            id_switches_per_min: 0.05,
            lane_hysteresis: 0.3,
        }
    }

    /// An onboard radar and camera tracker: noisier still, with frequent dropouts and id
    /// switches.
    pub fn onboard() -> Self {
        Self {
            bias: (0.35, 0.15),
            bias_tau_s: 1.0,
            jitter: (0.15, 0.06),
            outliers: (0.003, 1.5),
            dropouts: (0.04, 0.5),
            id_switches_per_min: 0.2,
            lane_hysteresis: 0.25,
        }
    }

    /// A perfect sensor (tests of the simulator itself).
    pub fn exact() -> Self {
        Self {
            bias: (0.0, 0.0),
            bias_tau_s: 1.0,
            jitter: (0.0, 0.0),
            outliers: (0.0, 0.0),
            dropouts: (0.0, 0.0),
            id_switches_per_min: 0.0,
            lane_hysteresis: 0.0,
        }
    }

    /// The names [`Sensor::named`] knows.
    pub const PRESETS: [&'static str; 4] = ["drone", "ngsim", "onboard", "exact"];

    /// The name of the preset this sensor is, or "custom".
    pub fn name(&self) -> &'static str {
        Self::PRESETS.into_iter().find(|name| Self::named(name).as_ref() == Some(self)).unwrap_or("custom")
    }

    /// The preset called `name`: drone, ngsim, onboard or exact.
    pub fn named(name: &str) -> Option<Self> {
        Some(match name {
            "drone" => Self::drone(),
            "ngsim" => Self::ngsim(),
            "onboard" => Self::onboard(),
            "exact" => Self::exact(),
            _ => return None,
        })
    }
}

/// The tracker's state for one simulated vehicle.
#[derive(Debug, Clone, Copy)]
struct TrackState {
    id: u32,
    bias: (f32, f32),
    /// Frames still missing in the current dropout.
    missing: u32,
    lane_id: Option<i32>,
}

#[derive(Debug, Clone, Copy)]
struct Obs {
    id: u32,
    xc: f32,
    yc: f32,
    length: f32,
    width: f32,
    xv: f32,
    yv: f32,
    xa: f32,
    lane_id: i32,
}

/// Records the observed section frame by frame.
#[derive(Debug)]
pub struct Recorder {
    road: Road,
    sensor: Sensor,
    dt: f32,
    next_id: u32,
    states: BTreeMap<(Direction, u64), TrackState>,
    active: BTreeMap<u32, VehicleLog>,
    finished: Vec<VehicleLog>,
}

impl Recorder {
    pub fn new(road: Road, sensor: Sensor, dt: f32) -> Self {
        Self {
            road,
            sensor,
            dt,
            next_id: 1,
            states: BTreeMap::new(),
            active: BTreeMap::new(),
            finished: Vec::new(),
        }
    }

    /// Records one frame of one carriageway.
    pub fn observe(&mut self, frame: u32, dir: Direction, traffic: &Traffic, rng: &mut StdRng) {
        let obs = self.measure(dir, traffic, rng);
        let sign = if dir == Direction::Lower { 1.0 } else { -1.0 };
        let lane_from_left = |o: &Obs| if dir == Direction::Lower { o.lane_id } else { -o.lane_id };
        for (k, me) in obs.iter().enumerate() {
            let candidates: Vec<Candidate<usize>> = obs
                .iter()
                .enumerate()
                .filter(|(j, _)| *j != k)
                .map(|(j, o)| Candidate {
                    key: j,
                    lane_offset: lane_from_left(o) - lane_from_left(me),
                    dx: sign * (o.xc - me.xc),
                    length: o.length,
                })
                .collect();
            let slots = assign_slots(me.length, &candidates, f32::INFINITY);
            let neighbours = NEIGHBOUR_SLOTS.map(|s| slots[s].map_or(0, |j| obs[j].id));
            let preceding = slots[slot::PRECEDING].map(|j| &obs[j]);
            let row = self.row(frame, dir, me, preceding, neighbours);
            if let Some(log) = self.active.get_mut(&me.id) {
                log.rows.push(row);
            }
        }
    }

    fn open_log(&mut self, v: &Vehicle, dir: Direction) -> u32 {
        let id = self.next_id;
        self.next_id += 1;
        let log = VehicleLog {
            id,
            class: v.spec.class,
            direction: dir,
            length: v.spec.length,
            width: v.spec.width,
            rows: Vec::new(),
        };
        self.active.insert(id, log);
        id
    }

    fn close_log(&mut self, id: u32) {
        if let Some(log) = self.active.remove(&id) {
            self.finished.push(log);
        }
    }

    fn measure(&mut self, dir: Direction, traffic: &Traffic, rng: &mut StdRng) -> Vec<Obs> {
        let (road, sensor, dt) = (self.road, self.sensor, self.dt);
        let rho = (-dt / sensor.bias_tau_s.max(1e-3)).exp();
        let innovation = (1.0 - rho * rho).sqrt();
        let sign = if dir == Direction::Lower { 1.0 } else { -1.0 };
        let mut out = Vec::new();
        let mut seen = Vec::new();
        for v in traffic.vehicles.iter().filter(|v| road.in_section(v.s)) {
            let key = (dir, v.uid);
            seen.push(key);
            let mut st = match self.states.get(&key) {
                Some(st) => *st,
                None => TrackState { id: self.open_log(v, dir), bias: (0.0, 0.0), missing: 0, lane_id: None },
            };
            let n: [f32; 6] = std::array::from_fn(|_| StandardNormal.sample(rng));
            st.bias.0 = rho * st.bias.0 + innovation * sensor.bias.0 * n[0];
            st.bias.1 = rho * st.bias.1 + innovation * sensor.bias.1 * n[1];
            let per_frame = |per_s: f32| per_s * dt;
            if st.missing == 0 && rng.random::<f32>() < per_frame(sensor.id_switches_per_min / 60.0) {
                self.close_log(st.id);
                st.id = self.open_log(v, dir);
                st.lane_id = None;
                st.missing = rng.random_range(1..=8);
            } else if st.missing == 0 && rng.random::<f32>() < per_frame(sensor.dropouts.0) {
                let mean = (sensor.dropouts.1 / dt).max(1.0);
                st.missing = 1 + (rng.random::<f32>().max(1e-6).ln() * -mean) as u32;
            }
            if st.missing > 0 {
                st.missing -= 1;
                self.states.insert(key, st);
                continue;
            }
            let outlier = if rng.random::<f32>() < sensor.outliers.0 { sensor.outliers.1 } else { 0.0 };
            let err_s = st.bias.0 + sensor.jitter.0 * n[2] + outlier * n[4];
            let err_y = st.bias.1 + sensor.jitter.1 * n[3] + 0.5 * outlier * n[5];
            let yc = road.image_y(dir, v.lateral(road.lane_width)) + err_y;
            let lane_id = self.lane_id(dir, yc, st.lane_id);
            st.lane_id = Some(lane_id);
            self.states.insert(key, st);
            // Neighbours are found from the values as written (2 decimals), so the
            // neighbour columns agree exactly with the positions in the file.
            let length = quantize(v.spec.length);
            let x = quantize(road.image_x(dir, v.s + err_s) - v.spec.length / 2.0);
            out.push(Obs {
                id: st.id,
                xc: x + length / 2.0,
                yc,
                length,
                width: v.spec.width,
                xv: sign * v.v,
                yv: 0.0,
                xa: sign * v.a,
                lane_id,
            });
        }
        seen.sort_unstable();
        let gone: Vec<(Direction, u64)> =
            self.states.keys().filter(|k| k.0 == dir && seen.binary_search(k).is_err()).copied().collect();
        for key in gone {
            if let Some(st) = self.states.remove(&key) {
                self.close_log(st.id);
            }
        }
        out
    }

    /// highD laneId of a measured centre `yc`, keeping `previous` until the centre is
    /// `lane_hysteresis` past the marking.
    fn lane_id(&self, dir: Direction, yc: f32, previous: Option<i32>) -> i32 {
        let now = self.road.lane_id(yc);
        let Some(prev) = previous.filter(|p| *p != now) else { return now };
        let lat = self.road.lat_of_image_y(dir, yc);
        let prev_lat = if dir == Direction::Lower {
            prev - self.road.lane_id(self.road.image_y(dir, 0.0))
        } else {
            self.road.lane_id(self.road.image_y(dir, 0.0)) - prev
        } as f32;
        // Distance past the marking between the previous lane and the measured one, m.
        let past = ((lat - prev_lat).abs() - 0.5) * self.road.lane_width;
        if past > self.sensor.lane_hysteresis {
            now
        } else {
            prev
        }
    }

    fn row(&self, frame: u32, dir: Direction, me: &Obs, prec: Option<&Obs>, neighbours: [u32; 8]) -> Row {
        let len = self.road.section_length();
        let (front, back) = match dir {
            Direction::Lower => (len - me.xc, me.xc),
            Direction::Upper => (me.xc, len - me.xc),
        };
        let (mut dhw, mut thw, mut ttc, mut prec_v) = (0.0, 0.0, 0.0, 0.0);
        if let Some(p) = prec {
            dhw = ((p.xc - me.xc).abs() - (p.length + me.length) / 2.0).max(0.0);
            let (v, vp) = (me.xv.abs(), p.xv.abs());
            thw = if v > 0.01 { dhw / v } else { 0.0 };
            ttc = if v > vp + 0.01 { dhw / (v - vp) } else { 0.0 };
            prec_v = p.xv;
        }
        Row {
            frame,
            id: me.id,
            values: [
                quantize(me.xc - me.length / 2.0),
                me.yc - me.width / 2.0,
                me.length,
                me.width,
                me.xv,
                me.yv,
                me.xa,
                0.0,
                front,
                back,
                dhw,
                thw,
                ttc,
                prec_v,
            ],
            neighbours,
            lane_id: me.lane_id,
        }
    }

    /// Removes and returns the logs of ids that ended (vehicle gone or id switched), in id
    /// order.
    pub fn take_finished(&mut self) -> Vec<VehicleLog> {
        let mut done = std::mem::take(&mut self.finished);
        done.sort_by_key(|l| l.id);
        done
    }

    /// Every log still open (end of the recording), in id order.
    pub fn take_all(&mut self) -> Vec<VehicleLog> {
        let mut done = self.take_finished();
        done.extend(std::mem::take(&mut self.active).into_values());
        done.sort_by_key(|l| l.id);
        done
    }
}

/// The value a reader gets back from the file's 2-decimal text.
fn quantize(v: f32) -> f32 {
    format!("{v:.2}").parse().unwrap_or(v)
}
