//! Road geometry and its mapping to highD image coordinates.
//!
//! Lanes per direction are indexed from the left (0 = next to the median); the on-ramp's
//! acceleration lane is the rightmost, index `lanes`, and exists for `ramp.0 <= s <
//! ramp.1`. `s` is the distance along the driving direction from the road's start.

/// Which carriageway: highD drivingDirection 1 (upper, -x) or 2 (lower, +x).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Direction {
    Upper = 1,
    Lower = 2,
}

/// Geometry shared by both carriageways.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Road {
    /// Main lanes per direction.
    pub lanes: usize,
    pub lane_width: f32,
    /// Simulated length, m.
    pub length: f32,
    /// Observed (recorded) section `[start, end)` in `s`, m.
    pub section: (f32, f32),
    /// Acceleration lane of the on-ramp `[start, end)` in `s`, m.
    pub ramp: (f32, f32),
    /// Image y of the upper carriageway's outer edge, m.
    pub top: f32,
    /// Gap between the carriageways, m.
    pub median: f32,
}

impl Road {
    pub fn new(lanes: usize) -> Self {
        Self {
            lanes,
            lane_width: 3.75,
            length: 1300.0,
            section: (450.0, 870.0),
            ramp: (380.0, 680.0),
            top: 8.0,
            median: 2.0,
        }
    }

    pub fn ramp_lane(&self) -> usize {
        self.lanes
    }

    /// Lanes per direction including the acceleration lane.
    pub fn all_lanes(&self) -> usize {
        self.lanes + 1
    }

    pub fn section_length(&self) -> f32 {
        self.section.1 - self.section.0
    }

    pub fn in_section(&self, s: f32) -> bool {
        s >= self.section.0 && s < self.section.1
    }

    /// Image y of the upper carriageway's markings, top to bottom.
    pub fn upper_markings(&self) -> Vec<f32> {
        (0..=self.all_lanes()).map(|k| self.top + k as f32 * self.lane_width).collect()
    }

    /// Image y of the lower carriageway's markings, top to bottom.
    pub fn lower_markings(&self) -> Vec<f32> {
        let start = self.top + self.all_lanes() as f32 * self.lane_width + self.median;
        (0..=self.all_lanes()).map(|k| start + k as f32 * self.lane_width).collect()
    }

    /// Image y of a lateral position `lat` (lane index from the left, fractional).
    pub fn image_y(&self, dir: Direction, lat: f32) -> f32 {
        match dir {
            Direction::Upper => {
                let median_edge = self.top + self.all_lanes() as f32 * self.lane_width;
                median_edge - (lat + 0.5) * self.lane_width
            }
            Direction::Lower => self.lower_markings()[0] + (lat + 0.5) * self.lane_width,
        }
    }

    /// Image x of the centre at `s`.
    pub fn image_x(&self, dir: Direction, s: f32) -> f32 {
        match dir {
            Direction::Upper => self.section.1 - s,
            Direction::Lower => s - self.section.0,
        }
    }

    /// highD laneId of image y: areas between markings numbered from the top from 1.
    pub fn lane_id(&self, y: f32) -> i32 {
        let upper = self.upper_markings();
        let lower = self.lower_markings();
        let above = |m: &[f32]| m.iter().filter(|&&v| v <= y).count() as i32;
        if y < lower[0] {
            1 + above(&upper)
        } else {
            upper.len() as i32 + 1 + above(&lower)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lane_ids_follow_highd_numbering() {
        let road = Road::new(3);
        let u = road.upper_markings().len() as i32;
        assert_eq!(u, 5);
        for lane in 0..road.all_lanes() {
            let up = road.lane_id(road.image_y(Direction::Upper, lane as f32));
            assert_eq!(u - up, lane as i32, "upper lane {lane}");
            let low = road.lane_id(road.image_y(Direction::Lower, lane as f32));
            assert_eq!(low - (u + 2), lane as i32, "lower lane {lane}");
        }
    }
}
