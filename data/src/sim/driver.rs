//! Heterogeneous drivers and vehicles: cars (about 4.5 x 1.8 m) and trucks (12-18 x 2.5 m).

use rand::rngs::StdRng;
use rand::Rng;
use rand_distr::{Distribution, Normal};

use crate::track::VehicleClass;

/// IDM / MOBIL parameters and noise of one driver.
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
    /// MOBIL politeness.
    pub politeness: f32,
    /// Standard deviation of the acceleration noise (reaction noise), m/s^2.
    pub noise: f32,
    /// Duration of a lane change, s.
    pub lane_change_s: f32,
}

/// A vehicle as it enters the road.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleSpec {
    pub class: VehicleClass,
    pub length: f32,
    pub width: f32,
    pub driver: Driver,
}

fn normal(rng: &mut StdRng, mean: f32, sd: f32, lo: f32, hi: f32) -> f32 {
    let n = Normal::new(mean, sd).map_or(mean, |d| d.sample(rng));
    n.clamp(lo, hi)
}

/// Draws a vehicle; `truck` picks the class.
pub fn sample_vehicle(rng: &mut StdRng, truck: bool) -> VehicleSpec {
    if truck {
        VehicleSpec {
            class: VehicleClass::Truck,
            length: rng.random_range(12.0..18.0),
            width: normal(rng, 2.5, 0.05, 2.35, 2.6),
            driver: Driver {
                v0: normal(rng, 24.5, 1.2, 22.0, 27.5),
                time_gap: rng.random_range(1.5..2.2),
                a_max: rng.random_range(0.5..0.9),
                b_comf: 1.5,
                s0: 2.5,
                politeness: rng.random_range(0.3..1.0),
                noise: rng.random_range(0.02..0.1),
                lane_change_s: rng.random_range(5.0..7.0),
            },
        }
    } else {
        VehicleSpec {
            class: VehicleClass::Car,
            length: normal(rng, 4.6, 0.3, 3.8, 5.4),
            width: normal(rng, 1.82, 0.08, 1.6, 2.05),
            driver: Driver {
                v0: normal(rng, 34.0, 4.0, 25.0, 45.0),
                time_gap: rng.random_range(0.9..1.8),
                a_max: rng.random_range(0.7..1.5),
                b_comf: rng.random_range(1.5..2.5),
                s0: rng.random_range(1.5..2.5),
                politeness: rng.random_range(0.0..0.6),
                noise: rng.random_range(0.1..0.4),
                lane_change_s: rng.random_range(3.5..6.0),
            },
        }
    }
}
