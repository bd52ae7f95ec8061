//! The simulator: no collisions, counted lane changes, consistent neighbour columns,
//! determinism, and its files read back through the highD reader.

mod common;

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::OnceLock;

use lanecast_data::sim::{simulate, Sensor, SimConfig, SimSummary};
use lanecast_data::vocab::neighbours::{assign_slots, Candidate};
use lanecast_data::{extract_samples, highd, SampleConfig};

fn config(minutes: f32) -> SimConfig {
    SimConfig { minutes, seed: 7, flow: 1500.0, warmup_s: 60.0, ..SimConfig::default() }
}

fn recording() -> &'static (PathBuf, SimSummary) {
    static REC: OnceLock<(PathBuf, SimSummary)> = OnceLock::new();
    REC.get_or_init(|| {
        let dir = common::temp_dir("sim");
        let summary = simulate(&config(1.5), &dir, &mut |_, _| {}).expect("simulate");
        (dir, summary)
    })
}

#[derive(Debug, Clone)]
struct Row {
    frame: u32,
    id: u32,
    x: f32,
    width: f32,
    lane: i32,
    neighbours: [u32; 8],
}

fn rows() -> Vec<Row> {
    let path = recording().0.join("01_tracks.csv");
    let mut reader = csv::Reader::from_path(path).expect("open");
    reader
        .records()
        .map(|r| {
            let r = r.expect("row");
            let f = |i: usize| r[i].parse::<f32>().expect("number");
            let mut neighbours = [0u32; 8];
            for (k, n) in neighbours.iter_mut().enumerate() {
                *n = r[16 + k].parse().expect("id");
            }
            Row {
                frame: r[0].parse().expect("frame"),
                id: r[1].parse().expect("id"),
                x: f(2),
                width: f(4),
                lane: r[24].parse().expect("lane"),
                neighbours,
            }
        })
        .collect()
}

/// driving direction per vehicle id from tracksMeta, and numLaneChanges
fn meta() -> BTreeMap<u32, (u8, u32)> {
    let path = recording().0.join("01_tracksMeta.csv");
    let mut reader = csv::Reader::from_path(path).expect("open");
    reader
        .records()
        .map(|r| {
            let r = r.expect("row");
            (r[0].parse().expect("id"), (r[7].parse().expect("dir"), r[15].parse().expect("lc")))
        })
        .collect()
}

#[test]
fn no_overlapping_boxes_in_a_lane() {
    assert_eq!(recording().1.guard_hits, 0, "the overlap guard had to act");
    let mut by_lane: BTreeMap<(u32, i32), Vec<(f32, f32)>> = BTreeMap::new();
    for r in rows() {
        by_lane.entry((r.frame, r.lane)).or_default().push((r.x, r.x + r.width));
    }
    // Measurement noise (0.1 m) may shave a little off tight jam gaps; a collision would not.
    let tolerance = 0.3;
    for ((frame, lane), mut boxes) in by_lane {
        boxes.sort_by(|a, b| a.0.total_cmp(&b.0));
        for w in boxes.windows(2) {
            assert!(w[1].0 >= w[0].1 - tolerance, "frame {frame} lane {lane}: {w:?}");
        }
    }
}

#[test]
fn lane_changes_happen_and_are_counted() {
    let meta = meta();
    let mut last: BTreeMap<u32, i32> = BTreeMap::new();
    let mut counted: BTreeMap<u32, u32> = BTreeMap::new();
    for r in rows() {
        if let Some(prev) = last.insert(r.id, r.lane) {
            *counted.entry(r.id).or_default() += u32::from(prev != r.lane);
        }
    }
    let total: u32 = meta.values().map(|m| m.1).sum();
    assert!(total >= 10, "only {total} lane changes");
    assert_eq!(u64::from(total), recording().1.lane_changes);
    for (id, (_, n)) in &meta {
        assert_eq!(counted.get(id).copied().unwrap_or(0), *n, "vehicle {id}");
    }
    let directions: Vec<u8> = meta.values().map(|m| m.0).collect();
    assert!(directions.contains(&1) && directions.contains(&2));
}

#[test]
fn neighbour_columns_agree_with_positions() {
    let meta = meta();
    let mut frames: BTreeMap<u32, Vec<Row>> = BTreeMap::new();
    for r in rows() {
        frames.entry(r.frame).or_default().push(r);
    }
    let slots = [2, 7, 1, 4, 6, 3, 5, 8];
    let mut checked = 0;
    for rows in frames.values().step_by(10) {
        for me in rows {
            let dir = meta[&me.id].0;
            let sign = if dir == 2 { 1.0 } else { -1.0 };
            let from_left = |lane: i32| if dir == 2 { lane } else { -lane };
            let candidates: Vec<_> = rows
                .iter()
                .filter(|o| o.id != me.id && meta[&o.id].0 == dir)
                .map(|o| Candidate {
                    key: o.id as usize,
                    lane_offset: from_left(o.lane) - from_left(me.lane),
                    dx: sign * ((o.x + o.width / 2.0) - (me.x + me.width / 2.0)),
                    length: o.width,
                })
                .collect();
            let expect = assign_slots(me.width, &candidates, f32::INFINITY);
            for (k, slot) in slots.iter().enumerate() {
                let want = expect[*slot].map_or(0, |k| k as u32);
                assert_eq!(me.neighbours[k], want, "frame {} vehicle {} column {k}", me.frame, me.id);
            }
            if me.neighbours[0] != 0 {
                let p = rows.iter().find(|o| o.id == me.neighbours[0]).expect("preceding present");
                assert_eq!(p.lane, me.lane);
                assert!(sign * (p.x - me.x) > 0.0);
            }
            checked += 1;
        }
    }
    assert!(checked > 100);
}

#[test]
fn same_seed_same_bytes() {
    let a = common::temp_dir("sim-a");
    let b = common::temp_dir("sim-b");
    let cfg = SimConfig { warmup_s: 20.0, ..config(0.3) };
    simulate(&cfg, &a, &mut |_, _| {}).expect("a");
    simulate(&cfg, &b, &mut |_, _| {}).expect("b");
    for name in ["01_tracks.csv", "01_tracksMeta.csv", "01_recordingMeta.csv"] {
        let (x, y) = (std::fs::read(a.join(name)).expect("a"), std::fs::read(b.join(name)).expect("b"));
        assert!(x == y && !x.is_empty(), "{name} differs");
    }
    let other = common::temp_dir("sim-c");
    simulate(&SimConfig { seed: 8, ..cfg }, &other, &mut |_, _| {}).expect("c");
    assert_ne!(std::fs::read(a.join("01_tracks.csv")).ok(), std::fs::read(other.join("01_tracks.csv")).ok());
}

#[test]
fn simulated_files_read_back_and_make_samples() {
    let recs = highd::read_dir(&recording().0, 0.2).expect("read");
    let rec = &recs[0];
    assert_eq!(rec.tracks.len(), recording().1.vehicles);
    for t in &rec.tracks {
        let xs: Vec<f32> = t.points.iter().flatten().map(|p| p.x).collect();
        assert!(
            xs.len() < 2 || xs.last() > xs.first(),
            "mirrored traffic drives +x (track {}: {xs:?})",
            t.id
        );
        for p in t.points.iter().flatten() {
            // Velocities are estimated from noisy positions: a queued vehicle may show a
            // few cm/s backwards, never more.
            assert!(p.vx >= -0.5, "track {}: vx {}", t.id, p.vx);
            assert!((0..=3).contains(&p.lane), "lane {}", p.lane);
        }
    }
    let samples = extract_samples(rec, &SampleConfig::default());
    assert!(samples.len() > 50, "{} samples", samples.len());
    let with_neighbours = samples.iter().filter(|s| s.ids[1..].iter().any(|&id| id != 0)).count();
    assert!(with_neighbours * 2 > samples.len());
}

/// Krauß drivers drive the same scene without collisions and change lanes at about the rate
/// of IDM drivers (lane changes are judged with IDM accelerations for both families), and a
/// share outside 0..=1 is refused.
#[test]
fn krauss_drivers_share_the_road_safely() {
    let dir = common::temp_dir("sim-krauss");
    let mut cfg = config(1.5);
    cfg.population.krauss_share = 1.0;
    let krauss = simulate(&cfg, &dir, &mut |_, _| {}).expect("simulate");
    let idm = &recording().1;
    assert_eq!(krauss.guard_hits, 0, "the overlap guard had to act");
    assert_ne!(
        std::fs::read(dir.join("01_tracks.csv")).ok(),
        std::fs::read(recording().0.join("01_tracks.csv")).ok()
    );
    let rate = |s: &SimSummary| s.lane_changes as f64 / s.vehicles as f64;
    assert!(
        rate(&krauss) < 2.0 * rate(idm) + 0.05,
        "Krauß {:.3}, IDM {:.3} per vehicle",
        rate(&krauss),
        rate(idm)
    );
    assert!(krauss.mean_speed > 5.0, "{}", krauss.mean_speed);
    cfg.population.krauss_share = 1.5;
    let err = simulate(&cfg, &dir, &mut |_, _| {}).expect_err("share 1.5");
    assert!(err.to_string().contains("Krauss drivers"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn sensors_are_named_by_their_preset() {
    for name in Sensor::PRESETS {
        assert_eq!(Sensor::named(name).map(|s| s.name()), Some(name));
    }
    let mut custom = Sensor::drone();
    custom.jitter.0 *= 2.0;
    assert_eq!(custom.name(), "custom");
    assert!(Sensor::named("radar").is_none());
}
