//! Panel (a): the road seen from above, like the paper's Figures 9 and 10.

use plotters::coord::types::RangedCoordf32;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};

use crate::layout::{legend, text, Area, DrawResult, Entry};
use crate::{segments, tick, usable, ModeTrack, Scene, MIN_ALPHA, NODE_LABELS};

pub(crate) const TARGET: RGBColor = RGBColor(31, 119, 180);
const NEIGHBOUR: RGBColor = RGBColor(140, 140, 140);
const TRUTH: RGBColor = RGBColor(44, 160, 44);
const FUSED: RGBColor = RGBColor(214, 39, 40);
const MODE: RGBColor = RGBColor(128, 60, 170);
const MARKING: RGBColor = RGBColor(150, 150, 150);
const LEGEND_W: u32 = 330;

type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf32, RangedCoordf32>>;

pub(crate) fn draw<DB: DrawingBackend>(area: &Area<DB>, scene: &Scene, letter: char) -> DrawResult<DB> {
    let (w, _) = area.dim_in_pixel();
    let (plot_area, legend_area) = area.split_horizontally(w.saturating_sub(LEGEND_W));
    let (xr, yr) = ranges(scene);
    let mut chart = ChartBuilder::on(&plot_area)
        .caption(format!("({letter}) trajectories"), text(26, HPos::Center, VPos::Top))
        .margin(12)
        .x_label_area_size(6 + 52)
        .y_label_area_size(64)
        .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)?;
    chart
        .configure_mesh()
        .light_line_style(TRANSPARENT)
        .bold_line_style(RGBColor(232, 232, 232))
        .x_label_formatter(&|v| tick(*v))
        .y_label_formatter(&|v| tick(*v))
        .x_desc("x (m), driving direction")
        .y_desc("y (m), left positive")
        .label_style(text(19, HPos::Center, VPos::Center))
        .axis_desc_style(text(21, HPos::Center, VPos::Center))
        .draw()?;
    markings(&mut chart, &scene.lane_markings, xr)?;
    histories(&mut chart, &scene.history)?;
    modes(&mut chart, &scene.modes)?;
    line(&mut chart, &scene.truth, TRUTH.stroke_width(3))?;
    line(&mut chart, &scene.fused, FUSED.stroke_width(3))?;
    current_positions(&mut chart, &scene.history)?;
    legend(&legend_area, &entries(scene), (10, 70))
}

/// Axis ranges from everything drawn: x padded 4 % (at least 20 m wide), y covering the
/// lane markings and the data with 1 m to spare; both include the origin.
fn ranges(scene: &Scene) -> ((f32, f32), (f32, f32)) {
    let tracks = scene.history.iter().chain([&scene.truth, &scene.fused]);
    let tracks = tracks.chain(scene.modes.iter().map(|m| &m.points));
    let points: Vec<[f32; 2]> = tracks.flatten().copied().filter(|p| usable(p[0]) && usable(p[1])).collect();
    let xs = points.iter().map(|p| p[0]);
    let ys = points.iter().map(|p| p[1]).chain(scene.lane_markings.iter().copied().filter(|v| usable(*v)));
    let (x0, x1) = span(xs.chain([0.0]));
    let (y0, y1) = span(ys.chain([0.0]));
    let pad_x = ((x1 - x0) * 0.04).max((20.0 - (x1 - x0)) / 2.0).max(1.0);
    let pad_y = (1.0f32).max((4.0 - (y1 - y0)) / 2.0);
    ((x0 - pad_x, x1 + pad_x), (y0 - pad_y, y1 + pad_y))
}

fn span(values: impl Iterator<Item = f32>) -> (f32, f32) {
    values.fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)))
}

fn line<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    points: &[[f32; 2]],
    style: ShapeStyle,
) -> DrawResult<DB> {
    for run in segments(points) {
        chart.draw_series(LineSeries::new(run, style))?;
    }
    Ok(())
}

/// Inner lane lines dashed, the outermost two (road edges) solid, like a highway from above.
fn markings<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    ys: &[f32],
    (x0, x1): (f32, f32),
) -> DrawResult<DB> {
    let ys: Vec<f32> = ys.iter().copied().filter(|v| usable(*v)).collect();
    let (lo, hi) = span(ys.iter().copied());
    for &y in &ys {
        let style = MARKING.stroke_width(2);
        let ends = [(x0, y), (x1, y)];
        if ys.len() > 1 && (y == lo || y == hi) {
            chart.draw_series(LineSeries::new(ends, style))?;
        } else {
            chart.draw_series(DashedLineSeries::new(ends, 14, 10, style))?;
        }
    }
    Ok(())
}

fn histories<DB: DrawingBackend>(chart: &mut Chart<'_, DB>, history: &[Vec<[f32; 2]>]) -> DrawResult<DB> {
    for node in history.iter().skip(1) {
        line(chart, node, NEIGHBOUR.stroke_width(2))?;
    }
    match history.first() {
        Some(target) => line(chart, target, TARGET.stroke_width(3)),
        None => Ok(()),
    }
}

fn alpha(p: f32) -> f64 {
    if p.is_finite() {
        f64::from(p).clamp(MIN_ALPHA, 1.0)
    } else {
        MIN_ALPHA
    }
}

/// Index of the most probable mode (non-finite probabilities never win).
fn best_mode(modes: &[ModeTrack]) -> Option<usize> {
    let finite = modes.iter().enumerate().filter(|(_, m)| m.probability.is_finite());
    finite.max_by(|a, b| a.1.probability.total_cmp(&b.1.probability)).map(|(i, _)| i)
}

/// Least probable first, so the likely modes are drawn on top.
fn modes<DB: DrawingBackend>(chart: &mut Chart<'_, DB>, modes: &[ModeTrack]) -> DrawResult<DB> {
    let mut order: Vec<&ModeTrack> = modes.iter().collect();
    order.sort_by(|a, b| alpha(a.probability).total_cmp(&alpha(b.probability)));
    for m in order {
        line(chart, &m.points, MODE.mix(alpha(m.probability)).stroke_width(2))?;
    }
    Ok(())
}

/// A small box at each node's latest position, labelled with its slot.
fn current_positions<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    history: &[Vec<[f32; 2]>],
) -> DrawResult<DB> {
    for (node, points) in history.iter().enumerate() {
        let Some(p) = points.iter().rev().find(|p| usable(p[0]) && usable(p[1])) else { continue };
        let colour = if node == 0 { TARGET } else { NEIGHBOUR };
        let label = NODE_LABELS.get(node).map_or_else(|| node.to_string(), |s| (*s).to_string());
        let style = text(16, HPos::Center, VPos::Bottom);
        let (w, h) = chart.plotting_area().estimate_text_size(&label, &style)?;
        let (w, h) = (w as i32 / 2 + 3, h as i32 + 2);
        // A pale box behind the label keeps it readable where a line passes.
        let marker = EmptyElement::at((p[0], p[1]))
            + Rectangle::new([(-w, -8 - h), (w, -8)], WHITE.mix(0.8).filled())
            + Rectangle::new([(-9, -5), (9, 5)], colour.filled())
            + Rectangle::new([(-9, -5), (9, 5)], BLACK.stroke_width(1))
            + Text::new(label, (0, -9), style);
        chart.plotting_area().draw(&marker)?;
    }
    Ok(())
}

fn entries(scene: &Scene) -> Vec<Entry> {
    let mut out = Vec::new();
    let mut add = |style: ShapeStyle, dashed: bool, label: &str| {
        out.push(Entry { style, dashed, label: label.to_string() });
    };
    if !scene.lane_markings.is_empty() {
        add(MARKING.stroke_width(2), true, "lane markings");
    }
    if scene.history.first().is_some_and(|h| !h.is_empty()) {
        add(TARGET.stroke_width(3), false, "target history");
    }
    if scene.history.iter().skip(1).any(|h| !h.is_empty()) {
        add(NEIGHBOUR.stroke_width(2), false, "neighbour histories");
    }
    if !scene.truth.is_empty() {
        add(TRUTH.stroke_width(3), false, "ground truth");
    }
    if !scene.fused.is_empty() {
        add(FUSED.stroke_width(3), false, "fused prediction");
    }
    if let Some(best) = best_mode(&scene.modes).map(|i| &scene.modes[i]) {
        let label = format!("most probable mode:\n{} (p = {:.2})", best.label, best.probability);
        add(MODE.mix(alpha(best.probability)).stroke_width(2), false, &label);
    }
    if scene.modes.len() > 1 {
        add(MODE.mix(0.35).stroke_width(2), false, "other modes\n(opacity = probability)");
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_cover_markings_and_data_and_skip_nan() {
        let scene = Scene {
            lane_markings: vec![-5.5, -1.75, 1.75, f32::NAN],
            history: vec![vec![[-60.0, 0.0], [0.0, 0.0]], vec![], vec![[f32::INFINITY, 3.0]]],
            fused: vec![[150.0, 3.5], [f32::NAN, 1.0]],
            ..Scene::default()
        };
        let ((x0, x1), (y0, y1)) = ranges(&scene);
        assert!(x0 < -60.0 && x0 > -70.0 && x1 > 150.0 && x1 < 160.0, "{x0} {x1}");
        assert!(y0 <= -6.5 && y0 > -7.0 && (4.5..5.0).contains(&y1), "{y0} {y1}");
        let empty = ranges(&Scene::default());
        assert!(empty.0 .1 - empty.0 .0 >= 20.0 && empty.1 .1 - empty.1 .0 >= 4.0);
    }

    #[test]
    fn best_mode_ignores_nan() {
        let m = |p: f32| ModeTrack { probability: p, ..ModeTrack::default() };
        assert_eq!(best_mode(&[m(0.2), m(f32::NAN), m(0.5), m(0.3)]), Some(2));
        assert_eq!(best_mode(&[m(f32::NAN)]), None);
        assert_eq!(alpha(f32::NAN), MIN_ALPHA);
        assert_eq!(alpha(0.01), MIN_ALPHA);
        assert_eq!(alpha(3.0), 1.0);
    }
}
