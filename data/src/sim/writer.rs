//! Writes the highD layout: `NN_tracks.csv` (rows by id, then frame), `NN_tracksMeta.csv`
//! and `NN_recordingMeta.csv`.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use super::observe::VehicleLog;
use super::road::Road;
use crate::cache::partial_path;
use crate::error::DataError;
use crate::highd::{recording_paths, RECORDING_META_COLUMNS, TRACKS_COLUMNS, TRACKS_META_COLUMNS};
use crate::track::VehicleClass;

/// highD frame rate, Hz.
pub const FRAME_RATE: f32 = 25.0;

/// Per-vehicle summary as in `NN_tracksMeta.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackMeta {
    pub id: u32,
    pub class: VehicleClass,
    pub frames: u32,
    pub traveled: f32,
    pub lane_changes: u32,
    pub speed_sum: f64,
}

/// Streams vehicle logs into the three files of one recording, each written as `.partial`
/// and renamed by [`HighdWriter::finish`]: an interrupted or failed run leaves neither a
/// truncated recording nor damage to an earlier one of the same number (dropping the writer
/// unfinished removes its partial files).
#[derive(Debug)]
pub struct HighdWriter {
    paths: [PathBuf; 3],
    partials: [PathBuf; 3],
    tracks: csv::Writer<BufWriter<File>>,
    meta: csv::Writer<BufWriter<File>>,
    pending: BTreeMap<u32, VehicleLog>,
    next_id: u32,
    summaries: Vec<TrackMeta>,
    finished: bool,
}

impl Drop for HighdWriter {
    fn drop(&mut self) {
        if !self.finished {
            for p in &self.partials {
                let _ = std::fs::remove_file(p);
            }
        }
    }
}

fn rename(from: &Path, to: &Path) -> Result<(), DataError> {
    std::fs::rename(from, to).map_err(|e| DataError::io(to, e))
}

fn num(v: f32) -> String {
    let v = if v.abs() < 0.005 { 0.0 } else { v };
    format!("{v:.2}")
}

fn csv_err(path: &Path, e: csv::Error) -> DataError {
    DataError::format(path, e.to_string())
}

impl HighdWriter {
    pub fn create(dir: &Path, recording: u32) -> Result<Self, DataError> {
        std::fs::create_dir_all(dir).map_err(|e| DataError::io(dir, e))?;
        let paths = recording_paths(dir, &format!("{recording:02}"));
        let partials = paths.clone().map(|p| partial_path(&p));
        let open = |p: &Path| -> Result<csv::Writer<BufWriter<File>>, DataError> {
            let f = File::create(p).map_err(|e| DataError::io(p, e))?;
            Ok(csv::Writer::from_writer(BufWriter::with_capacity(1 << 20, f)))
        };
        let tracks = open(&partials[2])?;
        let meta = match open(&partials[1]) {
            Ok(meta) => meta,
            Err(e) => {
                let _ = std::fs::remove_file(&partials[2]);
                return Err(e);
            }
        };
        let mut w = Self {
            paths,
            partials,
            tracks,
            meta,
            pending: BTreeMap::new(),
            next_id: 1,
            summaries: Vec::new(),
            finished: false,
        };
        w.tracks.write_record(TRACKS_COLUMNS).map_err(|e| csv_err(&w.partials[2], e))?;
        w.meta.write_record(TRACKS_META_COLUMNS).map_err(|e| csv_err(&w.partials[1], e))?;
        Ok(w)
    }

    pub fn paths(&self) -> &[PathBuf; 3] {
        &self.paths
    }

    /// Queues finished vehicles; writes every vehicle whose id is next in order.
    pub fn push(&mut self, logs: Vec<VehicleLog>) -> Result<(), DataError> {
        for log in logs {
            self.pending.insert(log.id, log);
        }
        while let Some(log) = self.pending.remove(&self.next_id) {
            self.write_vehicle(&log)?;
            self.next_id += 1;
        }
        Ok(())
    }

    fn write_vehicle(&mut self, log: &VehicleLog) -> Result<(), DataError> {
        let p2 = self.partials[2].clone();
        for r in &log.rows {
            let mut rec: Vec<String> = vec![r.frame.to_string(), r.id.to_string()];
            rec.extend(r.values.iter().map(|v| num(*v)));
            rec.extend(r.neighbours.iter().map(u32::to_string));
            rec.push(r.lane_id.to_string());
            self.tracks.write_record(&rec).map_err(|e| csv_err(&p2, e))?;
        }
        let m = summarize(log);
        let (first, last) = match (log.rows.first(), log.rows.last()) {
            (Some(f), Some(l)) => (f.frame, l.frame),
            _ => return Ok(()),
        };
        let speeds = log.rows.iter().map(|r| r.values[4].abs());
        let min_v = speeds.clone().fold(f32::INFINITY, f32::min);
        let max_v = speeds.fold(0.0, f32::max);
        let positive_min = |k: usize| {
            let m = log.rows.iter().map(|r| r.values[k]).filter(|v| *v > 0.0).fold(f32::INFINITY, f32::min);
            if m.is_finite() {
                m
            } else {
                -1.0
            }
        };
        let class = match log.class {
            VehicleClass::Car => "Car",
            VehicleClass::Truck => "Truck",
            VehicleClass::Motorcycle => "Motorcycle",
        };
        let rec = [
            log.id.to_string(),
            num(log.length),
            num(log.width),
            first.to_string(),
            last.to_string(),
            m.frames.to_string(),
            class.to_string(),
            (log.direction as u8).to_string(),
            num(m.traveled),
            num(min_v),
            num(max_v),
            num((m.speed_sum / f64::from(m.frames.max(1))) as f32),
            num(positive_min(10)),
            num(positive_min(11)),
            num(positive_min(12)),
            m.lane_changes.to_string(),
        ];
        let p1 = self.partials[1].clone();
        self.meta.write_record(rec).map_err(|e| csv_err(&p1, e))?;
        self.summaries.push(m);
        Ok(())
    }

    /// Writes the remaining vehicles and the recording meta, then renames the three files
    /// into place (the recording meta last).
    pub fn finish(mut self, recording: u32, frames: u32, road: &Road) -> Result<Vec<TrackMeta>, DataError> {
        let rest: Vec<VehicleLog> = std::mem::take(&mut self.pending).into_values().collect();
        for log in &rest {
            self.write_vehicle(log)?;
        }
        let (p1, p2) = (self.partials[1].clone(), self.partials[2].clone());
        self.tracks.flush().map_err(|e| DataError::io(&p2, e))?;
        self.meta.flush().map_err(|e| DataError::io(&p1, e))?;
        let s = &self.summaries;
        let count = |c| s.iter().filter(|m| m.class == c).count();
        let markings = |m: Vec<f32>| m.iter().map(|v| num(*v)).collect::<Vec<_>>().join(";");
        let rec = [
            recording.to_string(),
            (FRAME_RATE as u32).to_string(),
            "0".to_string(),
            "-1.00".to_string(),
            "01.2026".to_string(),
            "Mon".to_string(),
            "08:00".to_string(),
            num(frames as f32 / FRAME_RATE),
            num(s.iter().map(|m| m.traveled).sum()),
            num(s.iter().map(|m| m.frames as f32 / FRAME_RATE).sum()),
            s.len().to_string(),
            count(VehicleClass::Car).to_string(),
            count(VehicleClass::Truck).to_string(),
            markings(road.upper_markings()),
            markings(road.lower_markings()),
        ];
        let p0 = &self.partials[0];
        let f = File::create(p0).map_err(|e| DataError::io(p0, e))?;
        let mut w = csv::Writer::from_writer(f);
        w.write_record(RECORDING_META_COLUMNS).map_err(|e| csv_err(p0, e))?;
        w.write_record(rec).map_err(|e| csv_err(p0, e))?;
        w.flush().map_err(|e| DataError::io(p0, e))?;
        for k in [2, 1, 0] {
            rename(&self.partials[k], &self.paths[k])?;
        }
        self.finished = true;
        Ok(std::mem::take(&mut self.summaries))
    }
}

fn summarize(log: &VehicleLog) -> TrackMeta {
    let lane_changes = log.rows.windows(2).filter(|w| w[0].lane_id != w[1].lane_id).count();
    let traveled = match (log.rows.first(), log.rows.last()) {
        (Some(a), Some(b)) => (b.values[0] - a.values[0]).abs(),
        _ => 0.0,
    };
    TrackMeta {
        id: log.id,
        class: log.class,
        frames: log.rows.len() as u32,
        traveled,
        lane_changes: lane_changes as u32,
        speed_sum: log.rows.iter().map(|r| f64::from(r.values[4].abs())).sum(),
    }
}
