//! highD reader: `NN_recordingMeta.csv`, `NN_tracksMeta.csv` and `NN_tracks.csv`, unchanged.
//!
//! highD: 25 Hz, metres, image coordinates (y grows downwards), `x`/`y` the top-left corner
//! of the bounding box, `width` the length along x and `height` the vehicle's width.
//! drivingDirection 1 is the upper carriageway driving towards -x, 2 the lower towards +x.
//! laneId numbers the lanes of both carriageways from the top, with one id for each area
//! between markings: with `u` upper markings the upper lanes are `2..=u` and the lower lanes
//! `u + 2..`.
//!
//! Into the conventions' road frame (x driving direction, y left, box centre):
//! upper: `x = -xc, y = yc`, lane index from the left `u - laneId`; lower: `x = xc, y = -yc`,
//! lane index `laneId - (u + 2)`. Only frames divisible by `frameRate * dt` are kept
//! (25 Hz -> 5 Hz). The velocity columns are not read: velocities are estimated from the kept
//! positions (`lanecast_vocab::kinematics`), as for every source.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::csvutil::{CsvFile, ID_RANGE, LANE_RANGE};
use crate::error::DataError;
use crate::track::{track_from_points, Recording, TrackPoint, VehicleClass};

pub const TRACKS_COLUMNS: [&str; 25] = [
    "frame",
    "id",
    "x",
    "y",
    "width",
    "height",
    "xVelocity",
    "yVelocity",
    "xAcceleration",
    "yAcceleration",
    "frontSightDistance",
    "backSightDistance",
    "dhw",
    "thw",
    "ttc",
    "precedingXVelocity",
    "precedingId",
    "followingId",
    "leftPrecedingId",
    "leftAlongsideId",
    "leftFollowingId",
    "rightPrecedingId",
    "rightAlongsideId",
    "rightFollowingId",
    "laneId",
];

pub const TRACKS_META_COLUMNS: [&str; 16] = [
    "id",
    "width",
    "height",
    "initialFrame",
    "finalFrame",
    "numFrames",
    "class",
    "drivingDirection",
    "traveledDistance",
    "minXVelocity",
    "maxXVelocity",
    "meanXVelocity",
    "minDHW",
    "minTHW",
    "minTTC",
    "numLaneChanges",
];

pub const RECORDING_META_COLUMNS: [&str; 15] = [
    "id",
    "frameRate",
    "locationId",
    "speedLimit",
    "month",
    "weekDay",
    "startTime",
    "duration",
    "totalDrivenDistance",
    "totalDrivenTime",
    "numVehicles",
    "numCars",
    "numTrucks",
    "upperLaneMarkings",
    "lowerLaneMarkings",
];

/// The three files of one recording, e.g. `dir/01_tracks.csv`.
pub fn recording_paths(dir: &Path, prefix: &str) -> [PathBuf; 3] {
    [
        dir.join(format!("{prefix}_recordingMeta.csv")),
        dir.join(format!("{prefix}_tracksMeta.csv")),
        dir.join(format!("{prefix}_tracks.csv")),
    ]
}

/// Prefixes (`01`, `02`, ...) of all recordings in `dir`, sorted.
pub fn list_recordings(dir: &Path) -> Result<Vec<String>, DataError> {
    let entries = std::fs::read_dir(dir).map_err(|e| DataError::io(dir, e))?;
    let mut prefixes = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|e| DataError::io(dir, e))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        if let Some(prefix) = name.strip_suffix("_tracks.csv") {
            prefixes.push(prefix.to_string());
        }
    }
    prefixes.sort();
    if prefixes.is_empty() {
        return Err(DataError::format(dir, "no *_tracks.csv files (highD layout)"));
    }
    Ok(prefixes)
}

/// Reads every recording of a highD directory at the model step `dt`.
pub fn read_dir(dir: &Path, dt: f32) -> Result<Vec<Recording>, DataError> {
    list_recordings(dir)?.iter().map(|p| read_recording(dir, p, dt)).collect()
}

/// Lane markings and frame rate of a recording.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordingMeta {
    pub id: u32,
    pub frame_rate: f32,
    pub upper_markings: Vec<f32>,
    pub lower_markings: Vec<f32>,
}

/// The lane markings of carriageway `road` (1 upper, 2 lower: `Track::road`) as lateral
/// positions in its road frame: the reader maps image y to `y` on the upper and to `-y` on the
/// lower carriageway, so the markings map the same way. Empty for an unknown road.
pub fn lane_markings(meta: &RecordingMeta, road: u8) -> Vec<f32> {
    match road {
        1 => meta.upper_markings.clone(),
        2 => meta.lower_markings.iter().map(|m| -m).collect(),
        _ => Vec::new(),
    }
}

#[derive(Debug, Clone, Copy)]
struct VehicleMeta {
    length: f32,
    width: f32,
    class: VehicleClass,
    direction: u8,
}

/// Reads one recording (`prefix` like `01`).
pub fn read_recording(dir: &Path, prefix: &str, dt: f32) -> Result<Recording, DataError> {
    let [rec_path, meta_path, tracks_path] = recording_paths(dir, prefix);
    let meta = read_recording_meta(&rec_path)?;
    let factor = frames_per_step(&rec_path, meta.frame_rate, dt)?;
    let vehicles = read_tracks_meta(&meta_path)?;
    let u = meta.upper_markings.len() as i32;
    let mut csv = CsvFile::open(&tracks_path)?;
    let cols: Vec<usize> = ["frame", "id", "x", "y", "width", "height", "laneId"]
        .into_iter()
        .map(|c| csv.column(c))
        .collect::<Result<_, _>>()?;
    let mut points: BTreeMap<u32, Vec<(i64, TrackPoint)>> = BTreeMap::new();
    let mut rows = 0u64;
    while csv.next_row()? {
        rows += 1;
        let frame = csv.parse_int(cols[0], "frame")?;
        if frame.rem_euclid(factor) != 0 {
            continue;
        }
        let id = csv.int_in(cols[1], "id", ID_RANGE)? as u32;
        let v = vehicles
            .get(&id)
            .ok_or_else(|| csv.malformed(format!("id {id} is not in {}", meta_path.display())))?;
        let f = |i: usize, what: &str| csv.coordinate(cols[i], what);
        let xc = f(2, "x")? + f(4, "width")? / 2.0;
        let yc = f(3, "y")? + f(5, "height")? / 2.0;
        let lane_id = csv.int_in(cols[6], "laneId", LANE_RANGE)? as i32;
        let p = if v.direction == 1 {
            TrackPoint::observation(-xc, yc, u - lane_id)
        } else {
            TrackPoint::observation(xc, -yc, lane_id - (u + 2))
        };
        points.entry(id).or_default().push((frame / factor, p));
    }
    let mut tracks = Vec::with_capacity(points.len());
    for (id, pts) in points {
        let v = vehicles[&id];
        let track = track_from_points(id, v.direction, v.class, (v.length, v.width), pts, dt)
            .map_err(|e| DataError::format(&tracks_path, e))?;
        tracks.extend(track);
    }
    Ok(Recording { id: meta.id, frames_per_step: factor, source_rows: rows, tracks })
}

fn frames_per_step(path: &Path, frame_rate: f32, dt: f32) -> Result<i64, DataError> {
    let factor = frame_rate * dt;
    if factor < 0.999 || (factor - factor.round()).abs() > 1e-3 {
        return Err(DataError::format(
            path,
            format!("frame rate {frame_rate} Hz cannot be downsampled to dt = {dt} s"),
        ));
    }
    Ok(factor.round() as i64)
}

/// Reads `NN_recordingMeta.csv` (one row).
pub fn read_recording_meta(path: &Path) -> Result<RecordingMeta, DataError> {
    let mut csv = CsvFile::open(path)?;
    let cols: Vec<usize> = ["id", "frameRate", "upperLaneMarkings", "lowerLaneMarkings"]
        .into_iter()
        .map(|c| csv.column(c))
        .collect::<Result<_, _>>()?;
    if !csv.next_row()? {
        return Err(DataError::format(path, "no recording row"));
    }
    Ok(RecordingMeta {
        id: csv.int_in(cols[0], "id", ID_RANGE)? as u32,
        frame_rate: csv.number(cols[1], "frameRate")?,
        upper_markings: parse_markings(&csv, cols[2], "upperLaneMarkings")?,
        lower_markings: parse_markings(&csv, cols[3], "lowerLaneMarkings")?,
    })
}

fn parse_markings(csv: &CsvFile, col: usize, what: &str) -> Result<Vec<f32>, DataError> {
    csv.str(col)
        .split(';')
        .filter(|s| !s.trim().is_empty())
        .map(|s| match s.trim().parse::<f32>() {
            Ok(v) if v.is_finite() => Ok(v),
            _ => Err(csv.malformed(format!("{what}: not a finite number: `{s}`"))),
        })
        .collect()
}

fn read_tracks_meta(path: &Path) -> Result<BTreeMap<u32, VehicleMeta>, DataError> {
    let mut csv = CsvFile::open(path)?;
    let cols: Vec<usize> = ["id", "width", "height", "class", "drivingDirection"]
        .into_iter()
        .map(|c| csv.column(c))
        .collect::<Result<_, _>>()?;
    let mut out = BTreeMap::new();
    while csv.next_row()? {
        let class = match csv.str(cols[3]).to_ascii_lowercase().as_str() {
            "car" | "van" => VehicleClass::Car,
            "truck" | "bus" => VehicleClass::Truck,
            "motorcycle" => VehicleClass::Motorcycle,
            other => return Err(csv.malformed(format!("class: unknown `{other}`"))),
        };
        let direction = csv.parse_int(cols[4], "drivingDirection")?;
        if !(1..=2).contains(&direction) {
            return Err(csv.malformed(format!("drivingDirection {direction}, expected 1 or 2")));
        }
        let meta = VehicleMeta {
            length: csv.size(cols[1], "width")?,
            width: csv.size(cols[2], "height")?,
            class,
            direction: direction as u8,
        };
        let id = csv.int_in(cols[0], "id", ID_RANGE)? as u32;
        if out.insert(id, meta).is_some() {
            return Err(csv.malformed(format!("id {id} appears twice")));
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lane_markings_follow_the_reader_frame() {
        let meta = RecordingMeta {
            id: 1,
            frame_rate: 25.0,
            upper_markings: vec![8.5, 12.3, 16.0],
            lower_markings: vec![21.0, 24.8, 28.6],
        };
        assert_eq!(lane_markings(&meta, 1), vec![8.5, 12.3, 16.0]);
        assert_eq!(lane_markings(&meta, 2), vec![-21.0, -24.8, -28.6]);
        assert!(lane_markings(&meta, 3).is_empty());
        // A lower-carriageway vehicle whose centre is at image y = 23 is between the first two
        // markings in the road frame too (the reader sets y = -yc).
        let y = -23.0;
        let m = lane_markings(&meta, 2);
        assert!(m[1] < y && y < m[0]);
    }
}
