//! Heterogeneous drivers and vehicles. A [`Population`] (drawn per recording by a profile)
//! sets the distributions; every vehicle draws its own parameters from it.

use rand::rngs::StdRng;
use rand::Rng;
use rand_distr::{Distribution, LogNormal, Normal};

use crate::track::VehicleClass;

/// Car-following, lane-changing and lane-keeping parameters and noise of one driver.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Driver {
    /// Desired speed, m/s.
    pub v0: f32,
    /// Desired time gap, s.
    pub time_gap: f32,
    /// Maximum acceleration, m/s^2.
    pub a_max: f32,
    /// Comfortable deceleration, m/s^2.
    pub b_comf: f32,
    /// Jam distance, m.
    pub s0: f32,
    /// Coolness of the ACC model (0 plain IDM: string-unstable, oscillating queues; 0.99 the
    /// published ACC value: smooth).
    pub coolness: f32,
    /// MOBIL politeness.
    pub politeness: f32,
    /// Standard deviation of the acceleration noise (reaction noise), m/s^2.
    pub noise: f32,
    /// Duration of a discretionary lane change, s.
    pub lane_change_s: f32,
    /// Consecutive 1 s decisions a discretionary change must look worth it before the driver
    /// makes it (drivers do not change for a fleeting advantage).
    pub patience: u8,
    /// Standard deviation of the lateral wander inside the lane, m.
    pub wander: f32,
    /// Where in the lane the driver keeps on average (positive to the right), m.
    pub lane_offset: f32,
    pub following: Following,
}

/// The car-following model a driver follows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Following {
    /// IDM with the constant-acceleration heuristic ([`super::idm`]).
    Acc,
    /// The Krauß safe-speed model ([`super::krauss`]).
    Krauss,
}

#[cfg(test)]
impl Driver {
    /// A calm car driver for the unit tests of the car-following models.
    pub(crate) fn for_tests(following: Following) -> Self {
        Self {
            v0: 33.0,
            time_gap: 1.4,
            a_max: 1.2,
            b_comf: 2.0,
            s0: 2.0,
            coolness: 0.99,
            politeness: 0.3,
            noise: 0.0,
            lane_change_s: 4.0,
            patience: 1,
            wander: 0.0,
            lane_offset: 0.0,
            following,
        }
    }
}

/// A vehicle as it enters the road.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleSpec {
    pub class: VehicleClass,
    pub length: f32,
    pub width: f32,
    pub driver: Driver,
}

/// The driver and vehicle distributions of one recording.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Population {
    /// Desired speed of cars: mean and standard deviation, m/s.
    pub car_speed: (f32, f32),
    /// Desired speed of trucks: mean and standard deviation, m/s.
    pub truck_speed: (f32, f32),
    /// Median desired time gap of cars, s (log-normal, log-sd 0.3; trucks 1.3 times longer).
    pub time_gap: f32,
    /// Median maximum acceleration of cars, m/s^2 (trucks 0.45 times).
    pub a_max: f32,
    pub coolness: f32,
    /// Upper end of the uniform MOBIL politeness of cars.
    pub politeness: f32,
    /// MOBIL's threshold: the least acceleration gain a discretionary change needs, m/s^2.
    pub lane_change_threshold: f32,
    /// MOBIL's keep-right bias, m/s^2 (about 0.3 where the keep-right rule is kept, near 0
    /// where passing on the right is allowed).
    pub keep_right: f32,
    /// Median duration of a discretionary lane change, s (log-normal, log-sd 0.25).
    pub lane_change_s: f32,
    /// Range of the drivers' patience (decisions in a row a change must be worth it).
    pub patience: (u8, u8),
    /// Scale of the acceleration noise, m/s^2.
    pub noise: f32,
    /// Median standard deviation of the lateral wander inside a lane, m.
    pub wander: f32,
    /// Share of motorcycles among the non-trucks.
    pub motorcycle_share: f32,
    /// Share of drivers who follow the Krauß model instead of IDM/ACC.
    pub krauss_share: f32,
    /// Median maximum acceleration of the Krauß cars, m/s^2 (trucks 0.45 times): the model
    /// is used with the higher accelerations of its published and SUMO defaults.
    pub krauss_a_max: f32,
}

impl Default for Population {
    /// German motorway traffic without a speed limit, as in highD's recordings.
    fn default() -> Self {
        Self {
            car_speed: (35.0, 5.0),
            truck_speed: (24.0, 1.3),
            time_gap: 1.1,
            a_max: 1.2,
            coolness: 0.99,
            politeness: 0.5,
            lane_change_threshold: 0.7,
            keep_right: 0.3,
            lane_change_s: 7.0,
            patience: (3, 8),
            noise: 0.25,
            wander: 0.18,
            motorcycle_share: 0.0,
            krauss_share: 0.0,
            krauss_a_max: 2.6,
        }
    }
}

fn normal(rng: &mut StdRng, mean: f32, sd: f32, lo: f32, hi: f32) -> f32 {
    let n = Normal::new(mean, sd).map_or(mean, |d| d.sample(rng));
    n.clamp(lo, hi)
}

/// A log-normal draw with the given median and log-sd, clamped.
fn log_normal(rng: &mut StdRng, median: f32, log_sd: f32, lo: f32, hi: f32) -> f32 {
    let n = LogNormal::new(median.max(1e-3).ln(), log_sd).map_or(median, |d| d.sample(rng));
    n.clamp(lo, hi)
}

impl Population {
    /// Draws a vehicle of `class`.
    pub fn vehicle(&self, rng: &mut StdRng, class: VehicleClass) -> VehicleSpec {
        let mut spec = self.vehicle_of_family(rng, class);
        // Drawn only where the family is mixed, so IDM-only populations keep their streams.
        if self.krauss_share > 0.0 && rng.random::<f32>() < self.krauss_share {
            let d = &mut spec.driver;
            d.following = Following::Krauss;
            let median = if class == VehicleClass::Truck { 0.45 } else { 1.0 } * self.krauss_a_max;
            d.a_max = log_normal(rng, median, 0.15, 0.5, 3.5);
        }
        spec
    }

    fn vehicle_of_family(&self, rng: &mut StdRng, class: VehicleClass) -> VehicleSpec {
        let lane_change = log_normal(rng, self.lane_change_s, 0.25, 2.5, 12.0);
        let wander = log_normal(rng, self.wander, 0.35, 0.03, 0.6);
        match class {
            VehicleClass::Truck => VehicleSpec {
                class,
                length: rng.random_range(12.0..18.5),
                width: normal(rng, 2.5, 0.05, 2.35, 2.6),
                driver: Driver {
                    v0: normal(rng, self.truck_speed.0, self.truck_speed.1, 18.0, 30.0),
                    time_gap: log_normal(rng, 1.3 * self.time_gap, 0.2, 1.0, 3.5),
                    a_max: log_normal(rng, 0.45 * self.a_max, 0.2, 0.3, 1.0),
                    b_comf: 1.5,
                    s0: 2.5,
                    coolness: self.coolness,
                    politeness: rng.random_range(0.3..1.0),
                    noise: self.noise * rng.random_range(0.2..0.6),
                    lane_change_s: 1.2 * lane_change,
                    patience: rng.random_range(self.patience.0..=self.patience.1),
                    wander: 0.7 * wander,
                    lane_offset: normal(rng, 0.0, 0.1, -0.3, 0.3),
                    following: Following::Acc,
                },
            },
            VehicleClass::Car | VehicleClass::Motorcycle => {
                let moto = class == VehicleClass::Motorcycle;
                VehicleSpec {
                    class,
                    length: if moto {
                        normal(rng, 2.2, 0.15, 1.8, 2.6)
                    } else {
                        normal(rng, 4.6, 0.35, 3.6, 5.6)
                    },
                    width: if moto {
                        normal(rng, 0.85, 0.08, 0.7, 1.0)
                    } else {
                        normal(rng, 1.85, 0.08, 1.6, 2.1)
                    },
                    driver: Driver {
                        v0: normal(rng, self.car_speed.0, self.car_speed.1, 20.0, 55.0),
                        time_gap: log_normal(rng, self.time_gap, 0.3, 0.4, 3.0),
                        a_max: log_normal(rng, self.a_max, 0.25, 0.5, 3.0),
                        b_comf: rng.random_range(1.5..2.5),
                        s0: rng.random_range(1.5..2.5),
                        coolness: self.coolness,
                        politeness: rng.random_range(0.0..self.politeness.max(0.01)),
                        noise: self.noise * rng.random_range(0.5..1.5),
                        lane_change_s: if moto { 0.6 * lane_change } else { lane_change },
                        patience: rng.random_range(self.patience.0..=self.patience.1),
                        wander: if moto { 1.5 * wander } else { wander },
                        lane_offset: normal(rng, 0.0, 0.15, -0.4, 0.4),
                        following: Following::Acc,
                    },
                }
            }
        }
    }

    /// The class of the next vehicle entering a lane where trucks are allowed or not.
    pub fn class(&self, rng: &mut StdRng, truck_share: f32, trucks_allowed: bool) -> VehicleClass {
        if trucks_allowed && rng.random::<f32>() < truck_share {
            VehicleClass::Truck
        } else if rng.random::<f32>() < self.motorcycle_share {
            VehicleClass::Motorcycle
        } else {
            VehicleClass::Car
        }
    }
}
