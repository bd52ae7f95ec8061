//! NGSIM reader: the public US-101 / I-80 trajectory CSV, unchanged.
//!
//! Columns are matched by name, case-insensitively (the combined data set writes
//! `v_length`), so the variant with `O_Zone, D_Zone, Int_ID, Section_ID, Direction, Movement`
//! and `Location` works too. Feet -> metres, 10 Hz -> 5 Hz (even `Frame_ID`s are kept),
//! Lane_ID 1 is the leftmost lane, `Local_Y` is the front of the vehicle (centre = front -
//! length / 2), `Local_X` the lateral position to the right (y = -Local_X), `v_Class` 1
//! motorcycle, 2 auto, 3 truck. `v_Vel` is not read: velocities (both components) are
//! estimated from the kept positions (`lanecast_vocab::kinematics`), as for every source.
//! With a `Location` column each location becomes its own recording (ids 1, 2, ... in order
//! of first appearance).

use std::collections::BTreeMap;
use std::path::Path;

use crate::csvutil::{CsvFile, ID_RANGE, LANE_RANGE};
use crate::error::DataError;
use crate::track::{track_from_points, Recording, TrackPoint, VehicleClass};

pub const FEET: f32 = 0.3048;
/// NGSIM frame rate, Hz.
pub const FRAME_RATE: f32 = 10.0;

/// The columns of the public US-101 / I-80 files.
pub const COLUMNS: [&str; 18] = [
    "Vehicle_ID",
    "Frame_ID",
    "Total_Frames",
    "Global_Time",
    "Local_X",
    "Local_Y",
    "Global_X",
    "Global_Y",
    "v_Length",
    "v_Width",
    "v_Class",
    "v_Vel",
    "v_Acc",
    "Lane_ID",
    "Preceding",
    "Following",
    "Space_Headway",
    "Time_Headway",
];

type Points = BTreeMap<u32, (VehicleClass, (f32, f32), Vec<(i64, TrackPoint)>)>;

/// Reads an NGSIM trajectory file at model step `dt` (a multiple of 0.1 s).
pub fn read_file(path: &Path, dt: f32) -> Result<Vec<Recording>, DataError> {
    let factor = (FRAME_RATE * dt).round() as i64;
    if factor < 1 || (FRAME_RATE * dt - factor as f32).abs() > 1e-3 {
        return Err(DataError::Config(format!("NGSIM at 10 Hz cannot be downsampled to dt = {dt} s")));
    }
    let mut csv = CsvFile::open(path)?;
    let names = ["Vehicle_ID", "Frame_ID", "Local_X", "Local_Y", "v_Length"];
    let cols: Vec<usize> = names
        .into_iter()
        .chain(["v_Width", "v_Class", "Lane_ID"])
        .map(|c| csv.column(c))
        .collect::<Result<_, _>>()?;
    let location_col = csv.optional_column("Location");
    let mut locations: Vec<(String, Points, u64)> = Vec::new();
    while csv.next_row()? {
        let loc = location_col.map_or("", |c| csv.str(c)).to_string();
        let li = match locations.iter().position(|(l, _, _)| *l == loc) {
            Some(i) => i,
            None => {
                locations.push((loc, BTreeMap::new(), 0));
                locations.len() - 1
            }
        };
        locations[li].2 += 1;
        let frame = csv.parse_int(cols[1], "Frame_ID")?;
        if frame.rem_euclid(factor) != 0 {
            continue;
        }
        let id = csv.int_in(cols[0], "Vehicle_ID", ID_RANGE)? as u32;
        let f = |i: usize, what: &str| csv.coordinate(cols[i], what);
        let length = csv.size(cols[4], "v_Length")? * FEET;
        let width = csv.size(cols[5], "v_Width")? * FEET;
        let class = match csv.parse_int(cols[6], "v_Class")? {
            1 => VehicleClass::Motorcycle,
            2 => VehicleClass::Car,
            3 => VehicleClass::Truck,
            c => return Err(csv.malformed(format!("v_Class: unknown class {c}"))),
        };
        let p = TrackPoint::observation(
            f(3, "Local_Y")? * FEET - length / 2.0,
            -f(2, "Local_X")? * FEET,
            csv.int_in(cols[7], "Lane_ID", LANE_RANGE)? as i32 - 1,
        );
        let entry = locations[li].1.entry(id).or_insert((class, (length, width), Vec::new()));
        entry.2.push((frame / factor, p));
    }
    let mut out = Vec::with_capacity(locations.len());
    for (i, (_, vehicles, rows)) in locations.into_iter().enumerate() {
        let mut tracks = Vec::with_capacity(vehicles.len());
        for (id, (class, size, pts)) in vehicles {
            tracks.extend(
                track_from_points(id, 0, class, size, pts, dt).map_err(|e| DataError::format(path, e))?,
            );
        }
        out.push(Recording { id: i as u32 + 1, frames_per_step: factor, source_rows: rows, tracks });
    }
    Ok(out)
}
