//! Vehicle groups from a hand-made scene; the cache round trip.

mod common;

use lanecast_data::samples::feature;
use lanecast_data::{
    extract_samples, DataError, Lateral, MappedCache, Recording, Sample, SampleCache, SampleConfig, Split,
    Track, TrackPoint, VehicleClass,
};

const DT: f32 = 0.2;
const V: f32 = 30.0;

/// Lane centres: lane 0 at y = 0, lane 1 at -3.75, lane 2 at -7.5 (y positive left).
fn track(id: u32, road: u8, steps: std::ops::Range<i64>, x0: f32, lane: impl Fn(i64) -> (f32, i32)) -> Track {
    let points = steps
        .clone()
        .map(|k| {
            let (y, lane) = lane(k);
            Some(TrackPoint { x: x0 + V * DT * k as f32, y, vx: V, vy: 0.0, lane, confirmed: true })
        })
        .collect();
    Track { id, road, class: VehicleClass::Car, length: 4.5, width: 1.8, start: steps.start, points }
}

/// Target 1 changes from lane 1 to lane 0 (left), crossing the marking at step 30.
fn scene() -> Recording {
    let target = track(1, 2, 0..60, 0.0, |k| {
        let p = ((k as f32 - 25.0) / 10.0).clamp(0.0, 1.0);
        let y = -3.75 + 3.75 * p;
        (y, if k >= 30 { 0 } else { 1 })
    });
    let mut truck = track(4, 2, 10..60, -30.0, |_| (-7.5, 2));
    truck.class = VehicleClass::Truck;
    truck.length = 16.0;
    Recording {
        id: 5,
        frames_per_step: 5,
        source_rows: 0,
        tracks: vec![
            target,
            track(2, 2, 0..60, 20.0, |_| (-3.75, 1)),
            track(3, 2, 0..60, 1.0, |_| (0.0, 0)),
            truck,
            track(5, 2, 0..60, 40.0, |_| (-3.75, 1)),
            track(6, 1, 0..60, 0.5, |_| (-3.75, 1)),
        ],
    }
}

fn sample_at(samples: &[Sample], target: u32, frame: i64) -> &Sample {
    samples.iter().find(|s| s.target == target && s.frame == frame).expect("sample")
}

#[test]
fn slots_masks_and_frame() {
    let samples = extract_samples(&scene(), &SampleConfig::default());
    // T needs steps t-15..=t+25 inside 0..60, on the stride of 5: t in 15, 20, 25, 30.
    let frames: Vec<i64> = samples.iter().filter(|s| s.target == 1).map(|s| s.frame).collect();
    assert_eq!(frames, vec![75, 100, 125, 150]);
    let s = sample_at(&samples, 1, 75);
    // Node order: target, LP, P, RP, L, R, LF, F, RF.
    assert_eq!(s.ids, [1, 0, 2, 0, 3, 0, 0, 0, 4]);
    assert_eq!((s.history.len(), s.future.len()), (16, 25));
    let now = &s.history[15];
    assert_eq!(&now[0][..4], &[0.0, 0.0, V, 0.0]);
    assert!((now[2][feature::X] - 20.0).abs() < 1e-4 && now[2][feature::Y].abs() < 1e-4);
    assert!((now[4][feature::X] - 1.0).abs() < 1e-4 && (now[4][feature::Y] - 3.75).abs() < 1e-4);
    assert!((now[8][feature::X] + 30.0).abs() < 1e-4 && (now[8][feature::Y] + 3.75).abs() < 1e-4);
    assert_eq!(now[8][feature::CLASS], 1.0);
    assert_eq!(now[8][feature::LENGTH], 16.0);
    // The truck appears at step 10: history index 10 - (15 - 15) = 10.
    assert_eq!(s.history[9][8], [0.0; 8]);
    assert_eq!(s.history[10][8][feature::PRESENT], 1.0);
    // Empty slots stay zero.
    assert!(s.history.iter().chain(&s.future).all(|st| st[1] == [0.0; 8]));
    // History is oldest first: the target was 15 steps behind its current position.
    assert!((s.history[0][0][feature::X] + 15.0 * V * DT).abs() < 1e-3);
}

#[test]
fn lane_change_labelled_at_the_right_steps() {
    let samples = extract_samples(&scene(), &SampleConfig::default());
    let s = sample_at(&samples, 1, 150);
    // Future step k is model step 31 + k; the crossing at step 30 labels steps 10..=50.
    for (k, l) in s.lateral.iter().enumerate() {
        let want = if 31 + k <= 50 { Lateral::Left } else { Lateral::Keep };
        assert_eq!(*l, want, "future step {k}");
    }
    let early = sample_at(&samples, 1, 75);
    assert!(early.lateral.iter().all(|l| *l == Lateral::Left));
    let other = sample_at(&samples, 2, 75);
    assert!(other.lateral.iter().all(|l| *l == Lateral::Keep));
    assert!(s.longitudinal.iter().all(|l| *l as u8 == 0), "constant speed");
}

#[test]
fn cache_round_trip() {
    let cfg = SampleConfig::default();
    let samples = extract_samples(&scene(), &cfg);
    let dir = common::temp_dir("cache");
    let path = dir.join("samples.bin");
    let mut w = lanecast_data::CacheWriter::create(&path, &cfg).expect("create");
    for s in &samples {
        w.push(s).expect("push");
    }
    let header = w.finish().expect("finish");
    assert_eq!(header.count, samples.len() as u64);
    let back = SampleCache::read(&path).expect("read");
    assert_eq!((back.header.history, back.header.future, back.header.dt), (16, 25, 0.2));
    assert_eq!(back.samples, samples);

    std::fs::write(&path, b"not a cache at all, clearly not one").expect("write");
    let err = SampleCache::read(&path).expect_err("bad magic");
    assert!(matches!(err, DataError::Format { .. }), "{err}");
    let err = MappedCache::open(&path).expect_err("bad magic");
    assert!(matches!(err, DataError::Format { .. }), "{err}");
}

#[test]
fn mapped_cache_gives_the_records_one_by_one() {
    let cfg = SampleConfig::default();
    let samples = extract_samples(&scene(), &cfg);
    let path = common::temp_dir("mapped").join("samples.bin");
    let mut w = lanecast_data::CacheWriter::create(&path, &cfg).expect("create");
    samples.iter().for_each(|s| w.push(s).expect("push"));
    let header = w.finish().expect("finish");

    let mapped = MappedCache::open(&path).expect("open");
    assert_eq!((mapped.len(), mapped.header()), (samples.len(), header));
    for (i, s) in samples.iter().enumerate() {
        assert_eq!(&mapped.get(i).expect("get"), s);
        assert_eq!(mapped.split(i).expect("split"), s.split);
    }
    for split in Split::ALL {
        let want: Vec<usize> = (0..samples.len()).filter(|&i| samples[i].split == split).collect();
        assert_eq!(mapped.indices(split).expect("indices"), want);
    }
    let err = mapped.get(samples.len()).expect_err("past the end");
    assert!(err.to_string().contains(&format!("no record {}", samples.len())), "{err}");
}

#[test]
fn mapped_cache_names_the_file_and_the_bad_record() {
    let cfg = SampleConfig::default();
    let samples = extract_samples(&scene(), &cfg);
    let path = common::temp_dir("mapped-bad").join("samples.bin");
    let mut w = lanecast_data::CacheWriter::create(&path, &cfg).expect("create");
    let mut records = Vec::new();
    samples.iter().take(3).for_each(|s| lanecast_data::cache::encode_record(s, &mut records));
    let len = records.len() / 3;
    *records.last_mut().expect("records") = 9; // record 2: a longitudinal class that does not exist
    records[len + 16] = 7; // record 1: a split that does not exist
    w.push_encoded(&records).expect("push");
    w.finish().expect("finish");

    let mapped = MappedCache::open(&path).expect("the checksum matches: the records are what was written");
    assert!(mapped.get(0).is_ok());
    for (i, err) in [(1, mapped.split(1).expect_err("split")), (2, mapped.get(2).expect_err("get"))] {
        let text = err.to_string();
        assert!(
            text.contains(&path.display().to_string()) && text.contains(&format!("bad record {i}")),
            "{text}"
        );
    }
    assert!(mapped.indices(Split::Train).is_err());
}

/// A header whose step counts would overflow the record length, or whose dt is no time, is
/// refused by name, with a valid checksum over its (empty) records (2026-12-24 hunt: it once
/// panicked in the split scan).
#[test]
fn a_damaged_header_with_a_valid_checksum_is_refused() {
    let path = common::temp_dir("cache-header").join("samples.bin");
    let header = |history: u32, future: u32, dt: f32| {
        let mut b = b"LNCSAMPL".to_vec();
        for v in [2, history, future, 9, 8] {
            b.extend(u32::to_le_bytes(v));
        }
        b.extend(dt.to_le_bytes());
        b.extend(0u64.to_le_bytes());
        b.extend(crc32fast::hash(&[]).to_le_bytes());
        b.extend(0u32.to_le_bytes());
        b
    };
    for (bytes, want) in [
        (header(u32::MAX, 1, 0.2), "4294967295 history and 1 future steps, each must be 1-1000"),
        (header(16, 0, 0.2), "16 history and 0 future steps"),
        (header(16, 25, f32::NAN), "step dt = NaN s, not a positive time"),
        (header(16, 25, 0.0), "step dt = 0 s"),
    ] {
        std::fs::write(&path, bytes).expect("write");
        for err in [SampleCache::read(&path).expect_err(want), MappedCache::open(&path).expect_err(want)] {
            let text = err.to_string();
            assert!(text.contains(&path.display().to_string()) && text.contains(want), "{text}");
        }
    }
}

#[test]
fn a_cache_that_cannot_be_renamed_into_place_leaves_no_partial_file() {
    let dir = common::temp_dir("cache-into-dir");
    let target = dir.join("taken");
    std::fs::create_dir(&target).expect("mkdir");
    let cfg = SampleConfig::default();
    let mut w = lanecast_data::CacheWriter::create(&target, &cfg).expect("create");
    extract_samples(&scene(), &cfg).iter().for_each(|s| w.push(s).expect("push"));
    let err = w.finish().expect_err("a directory is in the way");
    assert!(err.to_string().contains("taken"), "{err}");
    assert!(!dir.join("taken.partial").exists(), "the partial file stays behind");
}
