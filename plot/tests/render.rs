//! Renders synthetic scenes into a temporary directory and checks what was written.

use std::path::Path;

use lanecast_plot::{render, ModeTrack, Scene, WIDTH};

const LATERAL: [&str; 3] = ["keep", "left", "right"];
const LONGITUDINAL: [&str; 3] = ["constant", "accelerate", "decelerate"];

/// A target changing to the left lane at 25 m/s, three neighbours, 9 modes, 9x9 adjacency.
fn lane_change_scene() -> Scene {
    let dt = 0.2;
    let target: Vec<[f32; 2]> = (0..16).map(|k| [(k as f32 - 15.0) * dt * 25.0, 0.0]).collect();
    let path = |lateral: f32, speed: f32| -> Vec<[f32; 2]> {
        (1..=25).map(|k| [k as f32 * dt * speed, lateral * (k as f32 / 25.0)]).collect()
    };
    let shift =
        |dx: f32, dy: f32| -> Vec<[f32; 2]> { target.iter().map(|p| [p[0] + dx, p[1] + dy]).collect() };
    let mut history = vec![target.clone(), vec![], shift(40.0, 0.0), vec![], vec![], shift(5.0, -3.75)];
    history.extend([shift(-30.0, 3.75), vec![], vec![]]);
    let probs = [0.05, 0.02, 0.01, 0.6, 0.2, 0.05, 0.03, 0.02, 0.02];
    let modes = (0..9)
        .map(|m| ModeTrack {
            label: format!("{} / {}", LATERAL[m / 3], LONGITUDINAL[m % 3]),
            probability: probs[m],
            points: path([0.0, 3.75, -3.75][m / 3], [25.0, 28.0, 22.0][m % 3]),
        })
        .collect();
    let lateral = (0..25).map(|k| [0.3 - 0.01 * k as f32, 0.65 + 0.01 * k as f32, 0.05]).collect();
    let adjacency: Vec<Vec<f32>> =
        (0..9).map(|i| (0..9).map(|j| ((i * 9 + j) % 7) as f32 / 7.0).collect()).collect();
    Scene {
        title: "synthetic & lane change <left>".to_string(),
        dt,
        lane_markings: vec![-5.625, -1.875, 1.875, 5.625],
        history,
        truth: path(3.6, 25.5),
        fused: path(3.2, 25.0),
        modes,
        lateral,
        longitudinal: vec![[0.8, 0.1, 0.1]; 25],
        adjacency_history: adjacency.clone(),
        adjacency_future: adjacency.iter().rev().cloned().collect(),
    }
}

fn png_of(paths: &[std::path::PathBuf]) -> image::RgbImage {
    assert_eq!(paths.len(), 2);
    assert_eq!(paths[0].extension().and_then(|e| e.to_str()), Some("png"));
    let bytes = std::fs::read(&paths[0]).expect("read png");
    image::load_from_memory_with_format(&bytes, image::ImageFormat::Png).expect("decode png").to_rgb8()
}

fn svg_of(paths: &[std::path::PathBuf]) -> String {
    assert_eq!(paths[1].extension().and_then(|e| e.to_str()), Some("svg"));
    std::fs::read_to_string(&paths[1]).expect("read svg")
}

/// Pixels within a small distance of an RGB colour.
fn pixels_near(img: &image::RgbImage, rgb: [u8; 3]) -> usize {
    img.pixels().filter(|p| p.0.iter().zip(rgb).all(|(a, b)| a.abs_diff(b) <= 12)).count()
}

/// Polylines stroked in a colour (plotters' SVG backend writes one per line series).
fn polylines(svg: &str, hex: &str) -> usize {
    svg.split("<polyline").skip(1).filter(|el| el.split('>').next().is_some_and(|a| a.contains(hex))).count()
}

#[test]
fn full_scene_writes_png_and_svg() {
    let dir = tempfile::tempdir().expect("tempdir");
    let stem = dir.path().join("nested").join("fig.v1");
    let paths = render(&lane_change_scene(), &stem).expect("render");
    // For looking at the figure by eye: LANECAST_PLOT_OUT=/tmp/x cargo test -p lanecast-plot
    if let Some(out) = std::env::var_os("LANECAST_PLOT_OUT") {
        render(&lane_change_scene(), Path::new(&out)).expect("render a copy");
    }
    assert_eq!(paths[0], dir.path().join("nested/fig.v1.png"));
    assert_eq!(paths[1], dir.path().join("nested/fig.v1.svg"));
    let img = png_of(&paths);
    assert_eq!(img.width(), WIDTH);
    assert_eq!(img.height(), 56 + 560 + 380 + 520);
    assert!(pixels_near(&img, [214, 39, 40]) > 300, "fused line (red) is missing");
    assert!(pixels_near(&img, [44, 160, 44]) > 300, "ground truth (green) is missing");
    assert!(pixels_near(&img, [31, 119, 180]) > 300, "target history (blue) is missing");
    let svg = svg_of(&paths);
    assert!(svg.contains("synthetic &amp; lane change &lt;left&gt;"), "title not escaped or missing");
    assert!(svg.contains("(e) future-guided adjacency"));
    assert!(svg.contains("left / constant (p = 0.60)"), "most probable mode's label is not in the legend");
    // Each count: the series drawn plus their legend samples (one stroke per legend entry).
    assert_eq!(polylines(&svg, "#D62728"), 2 + 2, "fused line, decelerate line");
    assert_eq!(polylines(&svg, "#2CA02C"), 2 + 2, "ground truth, accelerate line");
    assert_eq!(polylines(&svg, "#1F77B4"), 3 + 3, "target history, keep line, constant line");
    assert_eq!(polylines(&svg, "#8C8C8C"), 3 + 1, "3 neighbour histories");
    assert_eq!(polylines(&svg, "#803CAA"), 9 + 2, "9 modes, best and other modes in the legend");
    // Slot labels: LF marks a neighbour on the road and labels a row and a column of both
    // heatmaps; LP (absent) only labels the heatmaps.
    let label_count = |label: &str| svg.matches(&format!(">\n{label}\n</text>")).count();
    assert_eq!(label_count("LF"), 1 + 4);
    assert_eq!(label_count("LP"), 4);
}

#[test]
fn nan_and_empty_parts_render_without_panic() {
    let dir = tempfile::tempdir().expect("tempdir");
    let nan = f32::NAN;
    let scene = Scene {
        title: String::new(),
        dt: nan,
        lane_markings: vec![nan, f32::INFINITY],
        history: vec![vec![[nan, 0.0], [0.0, 0.0]], vec![], vec![[nan, nan]]],
        truth: vec![],
        fused: vec![[1.0, 0.0], [nan, 1.0], [3.0, 0.0], [4.0, 1e30]],
        modes: vec![ModeTrack { label: "nan".into(), probability: nan, points: vec![[nan, nan]] }],
        lateral: vec![[nan, 0.5, 0.5]],
        longitudinal: vec![],
        adjacency_history: vec![vec![nan; 9]],
        adjacency_future: vec![],
    };
    let paths = render(&scene, &dir.path().join("nan")).expect("render");
    let img = png_of(&paths);
    // A one-row heatmap gets the short heatmap row.
    assert_eq!((img.width(), img.height()), (WIDTH, 560 + 380 + 300));
    let svg = svg_of(&paths);
    // The fused line breaks at the NaN: two runs (the 1e30 point dropped) and its legend sample.
    assert_eq!(polylines(&svg, "#D62728"), 2 + 1);
    assert!(!svg.contains("ground truth"));

    let empty = render(&Scene::default(), &dir.path().join("empty")).expect("render empty");
    let img = png_of(&empty);
    assert_eq!((img.width(), img.height()), (WIDTH, 560));
    assert!(Path::new(&empty[1]).exists());
}

#[test]
fn unwritable_target_is_an_error() {
    let dir = tempfile::tempdir().expect("tempdir");
    let file = dir.path().join("a-file");
    std::fs::write(&file, b"x").expect("write");
    let err = render(&Scene::default(), &file.join("fig")).expect_err("a file is not a directory");
    assert!(err.to_string().contains("a-file"), "{err}");
}
