//! `lanecast simulate` then `lanecast plot` on the result: both figure files are written.

use std::path::Path;
use std::process::Command;

mod common;
use common::lanecast;

/// Width and height from a PNG's signature and IHDR chunk.
fn png_size(path: &Path) -> (u32, u32) {
    let bytes = std::fs::read(path).expect("read png");
    assert!(bytes.len() > 24, "{} is too short for a PNG", path.display());
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "not a PNG signature");
    assert_eq!(&bytes[12..16], b"IHDR");
    let be = |b: &[u8]| u32::from_be_bytes([b[0], b[1], b[2], b[3]]);
    (be(&bytes[16..20]), be(&bytes[20..24]))
}

#[test]
fn plot_a_simulated_lane_change() {
    let dir = std::env::temp_dir().join(format!("lanecast-plot-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    let rec = dir.join("highd");
    lanecast(["simulate", "--minutes", "1", "--seed", "9", "--out", "highd"], Some(&dir));

    let stem = dir.join("figs").join("fig");
    let stem = stem.to_str().expect("utf-8 temp path");
    let stdout = lanecast(["plot", "--highd", "highd", "--out", stem], Some(&dir));
    let (png, svg) = (dir.join("figs/fig.png"), dir.join("figs/fig.svg"));
    assert!(stdout.contains(&format!("wrote {}", png.display())), "{stdout}");
    assert!(stdout.contains(&format!("wrote {}", svg.display())), "{stdout}");
    assert!(stdout.contains("most probable mode") && stdout.contains("fused RMSE at 5.0 s"), "{stdout}");
    // The default sample is a lane change: its labels are not all keep.
    assert!(!stdout.contains("no lane change"), "{stdout}");
    let (w, h) = png_size(&png);
    assert_eq!(w, 1600);
    assert!(h > 560, "only the road panel was drawn: {h} px high");
    let svg = std::fs::read_to_string(&svg).expect("read svg");
    assert!(svg.contains("GIMTP prediction: recording 1") && svg.contains("lane markings"));

    let bad = Command::new(env!("CARGO_BIN_EXE_lanecast"))
        .args(["plot", "--index", "1000000", "--highd"])
        .arg(&rec)
        .arg("--out")
        .arg(dir.join("never"))
        .output()
        .expect("run plot");
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--index 1000000"));
    assert!(!dir.join("never.png").exists());
    let _ = std::fs::remove_dir_all(&dir);
}
