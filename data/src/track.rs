//! The common representation every reader produces: per-vehicle tracks at the model rate
//! in a road frame that already follows the conventions (x driving direction, y left).
//!
//! Velocities are never taken from a file: [`estimate_velocities`] computes them from the
//! positions at the model rate with `lanecast_vocab::kinematics`, the estimator the client's
//! frame builder applies too.

use lanecast_vocab::kinematics;
pub use lanecast_vocab::VehicleClass;

/// One vehicle state at one model step, in the road frame of its carriageway.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackPoint {
    /// Centre of the vehicle along the driving direction, m.
    pub x: f32,
    /// Centre of the vehicle across the road, positive to the left, m.
    pub y: f32,
    /// Velocity estimated from the positions (`lanecast_vocab::kinematics`), m/s; 0 where
    /// the point is not `confirmed`.
    pub vx: f32,
    pub vy: f32,
    /// Lane index counted from the leftmost lane (0); the left lane of `lane` is `lane - 1`.
    pub lane: i32,
    /// Whether the velocity is known: the estimator's window holds an earlier observation.
    /// An unconfirmed observation (the first of a track, or the first after a long dropout)
    /// counts as absent everywhere ([`Track::at`]) except where a recording is replayed as
    /// raw observations ([`Track::observed`]).
    pub confirmed: bool,
}

impl TrackPoint {
    /// An observation whose velocity is still to be estimated.
    pub fn observation(x: f32, y: f32, lane: i32) -> Self {
        Self { x, y, vx: 0.0, vy: 0.0, lane, confirmed: false }
    }
}

/// A vehicle's trajectory at the model rate; `points[k]` is model step `start + k`.
#[derive(Debug, Clone, PartialEq)]
pub struct Track {
    pub id: u32,
    /// Carriageway: vehicles on different roads are never neighbours.
    pub road: u8,
    pub class: VehicleClass,
    /// Length along the driving direction, m.
    pub length: f32,
    /// Width across the road, m.
    pub width: f32,
    pub start: i64,
    pub points: Vec<Option<TrackPoint>>,
}

impl Track {
    /// One past the last model step.
    pub fn end(&self) -> i64 {
        self.start + self.points.len() as i64
    }

    /// The confirmed point at `step` (position and velocity), if any.
    pub fn at(&self, step: i64) -> Option<&TrackPoint> {
        self.observed(step).filter(|p| p.confirmed)
    }

    /// The observation at `step`, confirmed or not: what a sensor reported.
    pub fn observed(&self, step: i64) -> Option<&TrackPoint> {
        if step < self.start {
            return None;
        }
        self.points.get((step - self.start) as usize)?.as_ref()
    }
}

/// All tracks of one recording at the model rate.
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    pub id: u32,
    /// Source frames per model step (5 for highD at 25 Hz, 2 for NGSIM at 10 Hz).
    pub frames_per_step: i64,
    /// Source rows read for this recording (for throughput reports).
    pub source_rows: u64,
    /// Sorted by id.
    pub tracks: Vec<Track>,
}

/// The longest time one track may span, first to last observation: a vehicle in a section
/// a camera or a drone sees, or a jam an onboard sensor follows. A longer span is a damaged
/// frame number, and would be held densely in memory.
pub const MAX_TRACK_SPAN_S: f32 = 3600.0;

/// Builds a track from sparse `(step, point)` observations at model step `dt`; sorts, drops
/// duplicates, leaves gaps empty and estimates the velocities. `Ok(None)` for no points; an
/// error (for the reader to put beside the file) for a span past [`MAX_TRACK_SPAN_S`].
pub(crate) fn track_from_points(
    id: u32,
    road: u8,
    class: VehicleClass,
    size: (f32, f32),
    mut points: Vec<(i64, TrackPoint)>,
    dt: f32,
) -> Result<Option<Track>, String> {
    points.sort_by_key(|(step, _)| *step);
    points.dedup_by_key(|(step, _)| *step);
    let (Some(&(start, _)), Some(&(last, _))) = (points.first(), points.last()) else {
        return Ok(None);
    };
    let span = last.saturating_sub(start);
    if span as f64 * f64::from(dt) > f64::from(MAX_TRACK_SPAN_S) {
        return Err(format!(
            "vehicle {id} spans model steps {start} to {last}, {:.0} s; a track may span at most \
             {MAX_TRACK_SPAN_S} s (a damaged frame number?)",
            span as f64 * f64::from(dt)
        ));
    }
    let end = last + 1;
    let mut dense = vec![None; (end - start) as usize];
    for (step, p) in points {
        dense[(step - start) as usize] = Some(p);
    }
    let mut track = Track { id, road, class, length: size.0, width: size.1, start, points: dense };
    estimate_velocities(&mut track, dt);
    Ok(Some(track))
}

/// Sets every point's velocity with the causal estimator of `lanecast_vocab::kinematics` at
/// model step `dt` (s), and whether it is confirmed.
pub fn estimate_velocities(track: &mut Track, dt: f32) {
    let positions: Vec<(i64, [f32; 2])> = track
        .points
        .iter()
        .enumerate()
        .filter_map(|(k, p)| p.map(|p| (track.start + k as i64, [p.x, p.y])))
        .collect();
    let mut first = 0;
    for (i, &(step, _)) in positions.iter().enumerate() {
        while positions[first].0 <= step - kinematics::WINDOW as i64 {
            first += 1;
        }
        let v = kinematics::velocity_at(step, &positions[first..=i], dt);
        if let Some(p) = track.points[(step - track.start) as usize].as_mut() {
            [p.vx, p.vy] = v.unwrap_or([0.0; 2]);
            p.confirmed = v.is_some();
        }
    }
}
