//! The readers accept a few rows in the exact public layouts.

mod common;

use lanecast_data::{highd, ngsim, DataError, VehicleClass};

const HIGHD_TRACKS: &str = "frame,id,x,y,width,height,xVelocity,yVelocity,xAcceleration,yAcceleration,frontSightDistance,backSightDistance,dhw,thw,ttc,precedingXVelocity,precedingId,followingId,leftPrecedingId,leftAlongsideId,leftFollowingId,rightPrecedingId,rightAlongsideId,rightFollowingId,laneId";
const HIGHD_META: &str = "id,width,height,initialFrame,finalFrame,numFrames,class,drivingDirection,traveledDistance,minXVelocity,maxXVelocity,meanXVelocity,minDHW,minTHW,minTTC,numLaneChanges";
const HIGHD_REC: &str = "id,frameRate,locationId,speedLimit,month,weekDay,startTime,duration,totalDrivenDistance,totalDrivenTime,numVehicles,numCars,numTrucks,upperLaneMarkings,lowerLaneMarkings";

/// Vehicle 1 on the upper carriageway (-x, laneId 3), vehicle 2 on the lower (+x, laneId 5).
fn write_highd(dir: &std::path::Path, tracks_extra: &str) {
    let rec = format!(
        "{HIGHD_REC}\n1,25,2,-1.00,09.2017,Wed,08:38,1047.79,1004129.95,31978.26,1047,817,230,8.51;12.59;16.43,21.00;24.96;28.80\n"
    );
    let meta = format!(
        "{HIGHD_META}\n1,4.85,2.12,1,10,10,Car,1,10.00,30.00,31.00,30.50,-1.00,-1.00,-1.00,0\n2,15.00,2.50,1,10,10,Truck,2,10.00,25.00,25.00,25.00,-1.00,-1.00,-1.00,0\n"
    );
    let mut tracks = format!("{HIGHD_TRACKS}\n");
    for frame in 1..=10 {
        let x1 = 300.0 - 1.2 * frame as f32;
        let x2 = 100.0 + 1.0 * frame as f32;
        tracks += &format!(
            "{frame},1,{x1:.2},13.50,4.85,2.12,-30.00,0.20,0.00,0.00,100.00,300.00,0.00,0.00,0.00,0.00,0,0,0,0,0,0,0,0,3\n"
        );
        tracks += &format!(
            "{frame},2,{x2:.2},21.50,15.00,2.50,25.00,-0.10,0.00,0.00,100.00,300.00,0.00,0.00,0.00,0.00,0,0,0,0,0,0,0,0,5\n"
        );
    }
    tracks += tracks_extra;
    std::fs::write(dir.join("01_recordingMeta.csv"), rec).expect("write");
    std::fs::write(dir.join("01_tracksMeta.csv"), meta).expect("write");
    std::fs::write(dir.join("01_tracks.csv"), tracks).expect("write");
}

#[test]
fn highd_mirrors_the_upper_carriageway_and_downsamples() {
    let dir = common::temp_dir("highd-ok");
    write_highd(&dir, "");
    let recs = highd::read_dir(&dir, 0.2).expect("read");
    assert_eq!(recs.len(), 1);
    let rec = &recs[0];
    assert_eq!((rec.id, rec.frames_per_step, rec.source_rows), (1, 5, 20));
    let upper = &rec.tracks[0];
    assert_eq!((upper.id, upper.road, upper.class), (1, 1, VehicleClass::Car));
    assert_eq!((upper.length, upper.width), (4.85, 2.12));
    // Frames 5 and 10 survive the 25 -> 5 Hz downsampling.
    assert_eq!((upper.start, upper.points.len()), (1, 2));
    let p = upper.points[0].expect("frame 5");
    let xc = 300.0 - 6.0 + 4.85 / 2.0;
    assert!((p.x + xc).abs() < 1e-3, "mirrored x {}", p.x);
    assert!((p.y - (13.5 + 1.06)).abs() < 1e-3);
    // The first observation has no velocity yet: it is not confirmed and counts as absent.
    assert!(!p.confirmed && upper.at(1).is_none() && upper.observed(1).is_some());
    // Velocities come from the positions, not from the file's columns (which say -30, 0.2).
    let p2 = upper.at(2).expect("frame 10");
    assert!((p2.vx - 30.0).abs() < 1e-3 && p2.vy.abs() < 1e-3, "{p2:?}");
    // Upper laneId 3 with 3 upper markings: the left (median-side) lane, index 0.
    assert_eq!(p.lane, 0);
    let lower = &rec.tracks[1];
    assert_eq!((lower.road, lower.class), (2, VehicleClass::Truck));
    let q = lower.points[1].expect("frame 10");
    assert!((q.x - (110.0 + 7.5)).abs() < 1e-3);
    assert!((q.y + (21.5 + 1.25)).abs() < 1e-3);
    assert!((q.vx - 25.0).abs() < 1e-3 && q.vy.abs() < 1e-3, "{q:?}");
    // Lower laneId 5 = u + 2: the left lane, index 0.
    assert_eq!(q.lane, 0);
}

#[test]
fn highd_malformed_row_reports_file_and_line() {
    let dir = common::temp_dir("highd-bad");
    write_highd(&dir, "15,1,abc,13.50,4.85,2.12,-30.00,0.20,0.00,0.00,100.00,300.00,0.00,0.00,0.00,0.00,0,0,0,0,0,0,0,0,3\n11,1,2\n");
    let err = highd::read_dir(&dir, 0.2).expect_err("bad row");
    match &err {
        DataError::Malformed { path, line, .. } => {
            assert!(path.ends_with("01_tracks.csv"));
            assert_eq!(*line, 22);
        }
        other => panic!("unexpected {other}"),
    }
    assert!(err.to_string().contains("line 22"), "{err}");
}

#[test]
fn highd_missing_column_is_named() {
    let dir = common::temp_dir("highd-missing");
    write_highd(&dir, "");
    let path = dir.join("01_tracks.csv");
    let text = std::fs::read_to_string(&path).expect("read").replacen(",laneId", ",lane", 1);
    std::fs::write(&path, text).expect("write");
    let err = highd::read_dir(&dir, 0.2).expect_err("missing");
    assert!(matches!(&err, DataError::MissingColumn { column, .. } if column == "laneId"), "{err}");
}

const NGSIM_HEADER: &str = "Vehicle_ID,Frame_ID,Total_Frames,Global_Time,Local_X,Local_Y,Global_X,Global_Y,v_Length,v_Width,v_Class,v_Vel,v_Acc,Lane_ID,Preceding,Following,Space_Headway,Time_Headway";

fn ngsim_rows() -> String {
    let mut s = format!("{NGSIM_HEADER}\n");
    for frame in 12..=15 {
        let y = 35.381 + 4.0 * (frame - 12) as f64;
        s += &format!(
            "2,{frame},437,{},16.467,{y:.3},6451137.641,1873344.962,14.5,4.9,2,40.00,0.00,2,0,0,0.00,0.00\n",
            1118846980200i64 + 100 * frame as i64
        );
    }
    s += "3,12,500,1118846981400,6.0,90.0,6451137.641,1873344.962,40.0,8.5,3,30.00,0.00,1,0,2,54.6,1.82\n";
    s += "3,14,500,1118846981600,6.0,96.0,6451137.641,1873344.962,40.0,8.5,3,30.00,0.00,1,0,2,54.6,1.82\n";
    s
}

#[test]
fn ngsim_feet_to_metres_front_to_centre() {
    let dir = common::temp_dir("ngsim-ok");
    let path = dir.join("trajectories-0750am-0805am.csv");
    std::fs::write(&path, ngsim_rows()).expect("write");
    let recs = ngsim::read_file(&path, 0.2).expect("read");
    assert_eq!(recs.len(), 1);
    let rec = &recs[0];
    assert_eq!((rec.frames_per_step, rec.source_rows), (2, 6));
    let car = &rec.tracks[0];
    assert_eq!((car.id, car.class), (2, VehicleClass::Car));
    assert!((car.length - 14.5 * 0.3048).abs() < 1e-4);
    assert!((car.width - 4.9 * 0.3048).abs() < 1e-4);
    // Even frames 12 and 14 survive: steps 6 and 7.
    assert_eq!((car.start, car.points.len()), (6, 2));
    let p = car.points[0].expect("frame 12");
    assert!((p.x - (35.381 - 14.5 / 2.0) * 0.3048).abs() < 1e-3, "x {}", p.x);
    assert!((p.y + 16.467 * 0.3048).abs() < 1e-4);
    assert!(!p.confirmed);
    let p2 = car.at(7).expect("frame 14");
    assert!((p2.vx - 40.0 * 0.3048).abs() < 1e-3, "8 ft in 0.2 s: {p2:?}");
    assert_eq!(p.lane, 1);
    let truck = &rec.tracks[1];
    assert_eq!((truck.class, truck.points[0].map(|p| p.lane)), (VehicleClass::Truck, Some(0)));
}

#[test]
fn ngsim_combined_layout_with_extra_columns() {
    let dir = common::temp_dir("ngsim-combined");
    let header = "Vehicle_ID,Frame_ID,Total_Frames,Global_Time,Local_X,Local_Y,Global_X,Global_Y,v_length,v_Width,v_Class,v_Vel,v_Acc,Lane_ID,O_Zone,D_Zone,Int_ID,Section_ID,Direction,Movement,Preceding,Following,Space_Headway,Time_Headway,Location";
    let body = "\
515,2330,1123,1118848075000,30.034,188.062,6042842.311,2133125.48,13,6.9,2,23.31,2.05,2,,,,,,,500,523,64.26,2.76,us-101
515,2332,1123,1118848075200,30.034,192.062,6042842.311,2133125.48,13,6.9,2,23.31,2.05,2,,,,,,,500,523,64.26,2.76,us-101
515,2330,1123,1118848075000,30.034,188.062,6042842.311,2133125.48,13,6.9,1,23.31,2.05,2,,,,,,,500,523,64.26,2.76,i-80
";
    let path = dir.join("ngsim.csv");
    std::fs::write(&path, format!("{header}\n{body}")).expect("write");
    let recs = ngsim::read_file(&path, 0.2).expect("read");
    assert_eq!(recs.len(), 2, "one recording per location");
    assert_eq!(recs[0].tracks[0].points.len(), 2);
    assert_eq!(recs[1].tracks[0].class, VehicleClass::Motorcycle);
}

#[test]
fn ngsim_malformed_row_and_missing_column() {
    let dir = common::temp_dir("ngsim-bad");
    let path = dir.join("bad.csv");
    let mut text = ngsim_rows();
    text += "4,12,500,1118846981400,6.0,ninety,0,0,14.0,6.0,2,30.00,0.00,1,0,2,0,0\n";
    std::fs::write(&path, &text).expect("write");
    let err = ngsim::read_file(&path, 0.2).expect_err("bad");
    assert!(matches!(err, DataError::Malformed { line: 8, .. }), "{err}");
    assert!(err.to_string().contains("Local_Y"), "{err}");
    let missing = ngsim_rows().replacen("Lane_ID", "Lane", 1);
    std::fs::write(&path, missing).expect("write");
    let err = ngsim::read_file(&path, 0.2).expect_err("missing");
    assert!(err.to_string().contains("missing column `Lane_ID`"), "{err}");
}

#[test]
fn non_finite_values_are_rejected_with_file_and_line() {
    let dir = common::temp_dir("ngsim-nan");
    let path = dir.join("nan.csv");
    for bad in ["NaN", "inf", "-inf"] {
        let text = ngsim_rows()
            + &format!("4,12,500,1118846981400,{bad},90.0,0,0,14.0,6.0,2,30.00,0.00,1,0,2,0,0\n");
        std::fs::write(&path, &text).expect("write");
        let err = ngsim::read_file(&path, 0.2).expect_err("non-finite");
        assert!(matches!(err, DataError::Malformed { line: 8, .. }), "{bad}: {err}");
        assert!(err.to_string().contains("Local_X: not a finite number"), "{err}");
        assert!(err.to_string().contains("nan.csv"), "{err}");
    }
    let dir = common::temp_dir("highd-nan");
    write_highd(&dir, "15,1,100.0,NaN,4.85,2.12,-30.00,0.20,0.00,0.00,100.00,300.00,0.00,0.00,0.00,0.00,0,0,0,0,0,0,0,0,3\n");
    let err = highd::read_dir(&dir, 0.2).expect_err("NaN y");
    assert!(
        matches!(&err, DataError::Malformed { line: 22, path, .. } if path.ends_with("01_tracks.csv")),
        "{err}"
    );
}

/// Values a reader once took in silence or crashed on (2026-12-24 hunt): each is an error
/// naming file, line and field.
#[test]
fn damaged_values_are_errors_not_wraps_or_crashes() {
    let row = |frame: &str, id: &str, x: &str, lane: &str| {
        format!("{frame},{id},{x},13.50,4.85,2.12,-30.00,0.20,0.00,0.00,100.00,300.00,0.00,0.00,0.00,0.00,0,0,0,0,0,0,0,0,{lane}\n")
    };
    let cases = [
        (row("15", "1", "3e38", "3"), "x: 300000000000000000000000000000000000000 is beyond"),
        (row("15", "1", "100.0", "4294967299"), "laneId: 4294967299 is outside -1000 to 1000"),
        (row("15", "4294967297", "100.0", "3"), "id: 4294967297 is outside 0 to 4294967295"),
        ("15,1,2\n".to_string(), "3 fields where the header has 25"),
    ];
    for (i, (extra, want)) in cases.iter().enumerate() {
        let dir = common::temp_dir(&format!("highd-damaged-{i}"));
        write_highd(&dir, extra);
        let err = highd::read_dir(&dir, 0.2).expect_err(want);
        let text = err.to_string();
        assert!(text.contains("01_tracks.csv: line 22") && text.contains(want), "{text}");
    }
}

/// A frame number far off would make the track span centuries: refused before any memory is
/// reserved for it. Two vehicles far apart in time are fine.
#[test]
fn a_track_spanning_more_than_an_hour_is_refused() {
    let dir = common::temp_dir("highd-far-frame");
    write_highd(&dir, "9000000000000000,1,100.0,13.50,4.85,2.12,-30.00,0.20,0.00,0.00,100.00,300.00,0.00,0.00,0.00,0.00,0,0,0,0,0,0,0,0,3\n");
    let err = highd::read_dir(&dir, 0.2).expect_err("far frame");
    assert!(err.to_string().contains("vehicle 1 spans model steps 1 to 1800000000000000"), "{err}");
    let dir = common::temp_dir("highd-far-vehicle");
    write_highd(&dir, "");
    let path = dir.join("01_tracks.csv");
    let text = std::fs::read_to_string(&path).expect("read");
    let shifted: String = text
        .lines()
        .map(|l| match l.split_once(",2,").and_then(|(f, rest)| Some((f.parse::<i64>().ok()?, rest))) {
            Some((frame, rest)) => format!("{},2,{rest}\n", frame + 900_000_000_000_000),
            None => format!("{l}\n"),
        })
        .collect();
    std::fs::write(&path, shifted).expect("write");
    let recs = highd::read_dir(&dir, 0.2).expect("two vehicles far apart");
    assert_eq!(recs[0].tracks[1].start, 180_000_000_000_001);
    // The sample path indexes steps sparsely (it once reserved memory for every step between).
    assert!(lanecast_data::extract_samples(&recs[0], &lanecast_data::SampleConfig::default()).is_empty());
}

#[test]
fn a_duplicate_vehicle_id_in_the_meta_file_is_refused() {
    let dir = common::temp_dir("highd-dup-meta");
    write_highd(&dir, "");
    let path = dir.join("01_tracksMeta.csv");
    let mut text = std::fs::read_to_string(&path).expect("read");
    text += "2,4.00,2.00,1,10,10,Car,2,10.00,25.00,25.00,25.00,-1.00,-1.00,-1.00,0\n";
    std::fs::write(&path, text).expect("write");
    let err = highd::read_dir(&dir, 0.2).expect_err("duplicate");
    assert!(err.to_string().contains("01_tracksMeta.csv: line 4: id 2 appears twice"), "{err}");
}
