//! Panels (d) and (e): the historical and the future-guided adjacency as heatmaps (the
//! paper's Figure 11 c, f), on one shared colour scale (viridis: lighter = stronger).

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};

use crate::layout::{text, Area, DrawResult};
use crate::{usable, Scene, NODE_LABELS};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Panel {
    History,
    Future,
}

impl Panel {
    fn title(self) -> &'static str {
        match self {
            Panel::History => "historical adjacency (step T)",
            Panel::Future => "future-guided adjacency",
        }
    }

    fn matrix(self, scene: &Scene) -> &[Vec<f32>] {
        match self {
            Panel::History => &scene.adjacency_history,
            Panel::Future => &scene.adjacency_future,
        }
    }
}

const CAPTION_H: i32 = 44;
const ROW_LABEL_W: i32 = 52;
const COL_LABEL_H: i32 = 34;
const BAR_W: i32 = 22;
const BAR_SPACE: i32 = 110;
const NO_DATA: RGBColor = RGBColor(225, 225, 225);

/// Whether a matrix has at least one cell.
pub(crate) fn has_cells(m: &[Vec<f32>]) -> bool {
    m.iter().any(|row| !row.is_empty())
}

/// The colour scale of both heatmaps: from min(0, smallest) to the largest usable value.
pub(crate) fn value_range(scene: &Scene) -> (f32, f32) {
    let cells = scene.adjacency_history.iter().chain(&scene.adjacency_future).flatten();
    let (lo, hi) = cells
        .copied()
        .filter(|v| usable(*v))
        .fold((0.0f32, f32::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)));
    if hi > lo {
        (lo, hi)
    } else {
        (lo, lo + 1.0)
    }
}

/// Viridis colour of `v` on `[lo, hi]`, grey for unusable values.
fn colour(v: f32, (lo, hi): (f32, f32)) -> RGBColor {
    if !usable(v) {
        return NO_DATA;
    }
    let t = ((v - lo) / (hi - lo)).clamp(0.0, 1.0);
    if t.is_finite() {
        ViridisRGB::get_color(t)
    } else {
        NO_DATA
    }
}

/// Tick labels of `n` rows or columns: the slot names for 9 nodes, `T` for the single row of
/// a target-only matrix, else indices.
fn labels(n: usize, row: bool) -> Vec<String> {
    match n {
        9 => NODE_LABELS.iter().map(|s| (*s).to_string()).collect(),
        1 if row => vec!["T".to_string()],
        _ => (0..n).map(|i| i.to_string()).collect(),
    }
}

/// Pixel geometry of the grid inside the panel.
struct Grid {
    x0: i32,
    y0: i32,
    cell: i32,
    rows: usize,
    cols: usize,
}

fn grid(w: i32, h: i32, rows: usize, cols: usize) -> Grid {
    let avail_w = (w - ROW_LABEL_W - BAR_SPACE - 20).max(1);
    let avail_h = (h - CAPTION_H - COL_LABEL_H - 16).max(1);
    let cell = (avail_w / cols.max(1) as i32).min(avail_h / rows.max(1) as i32).max(1);
    let grid_w = cell * cols as i32;
    let x0 = ROW_LABEL_W + 10 + (avail_w - grid_w) / 2;
    Grid { x0, y0: CAPTION_H + 6, cell, rows, cols }
}

pub(crate) fn draw<DB: DrawingBackend>(
    area: &Area<DB>,
    scene: &Scene,
    panel: Panel,
    range: (f32, f32),
    letter: char,
) -> DrawResult<DB> {
    let m = panel.matrix(scene);
    let (w, h) = area.dim_in_pixel();
    let (w, h) = (w as i32, h as i32);
    let caption = format!("({letter}) {}", panel.title());
    area.draw_text(&caption, &text(26, HPos::Center, VPos::Top), (w / 2, 12))?;
    let g = grid(w, h, m.len(), m.iter().map(Vec::len).max().unwrap_or(0));
    cells(area, m, &g, range)?;
    tick_labels(area, &g)?;
    colour_bar(area, &g, range, h)
}

fn cells<DB: DrawingBackend>(area: &Area<DB>, m: &[Vec<f32>], g: &Grid, range: (f32, f32)) -> DrawResult<DB> {
    let annotate = g.cell >= 36;
    for (r, row) in m.iter().enumerate() {
        for (c, &v) in row.iter().enumerate() {
            let (x, y) = (g.x0 + c as i32 * g.cell, g.y0 + r as i32 * g.cell);
            let fill = colour(v, range);
            area.draw(&Rectangle::new([(x, y), (x + g.cell, y + g.cell)], fill.filled()))?;
            if annotate && usable(v) {
                let light = (v - range.0) / (range.1 - range.0) > 0.6;
                let ink = if light { BLACK } else { WHITE };
                let style = text(15, HPos::Center, VPos::Center).color(&ink);
                area.draw_text(&format!("{v:.2}"), &style, (x + g.cell / 2, y + g.cell / 2))?;
            }
        }
    }
    let (x1, y1) = (g.x0 + g.cell * g.cols as i32, g.y0 + g.cell * g.rows as i32);
    area.draw(&Rectangle::new([(g.x0, g.y0), (x1, y1)], BLACK.stroke_width(1)))
}

fn tick_labels<DB: DrawingBackend>(area: &Area<DB>, g: &Grid) -> DrawResult<DB> {
    let style = text(19, HPos::Right, VPos::Center);
    for (r, label) in labels(g.rows, true).iter().enumerate() {
        area.draw_text(label, &style, (g.x0 - 8, g.y0 + r as i32 * g.cell + g.cell / 2))?;
    }
    let style = text(19, HPos::Center, VPos::Top);
    let below = g.y0 + g.rows as i32 * g.cell + 8;
    for (c, label) in labels(g.cols, false).iter().enumerate() {
        area.draw_text(label, &style, (g.x0 + c as i32 * g.cell + g.cell / 2, below))?;
    }
    Ok(())
}

/// A vertical gradient beside the grid, lo at the bottom, with five value ticks.
fn colour_bar<DB: DrawingBackend>(area: &Area<DB>, g: &Grid, (lo, hi): (f32, f32), h: i32) -> DrawResult<DB> {
    let x = g.x0 + g.cell * g.cols as i32 + 24;
    let top = g.y0;
    let height = (g.cell * g.rows as i32).max(180).min(h - top - 20).max(20);
    for k in 0..height {
        let t = 1.0 - k as f32 / (height - 1).max(1) as f32;
        let c = ViridisRGB::get_color(t);
        area.draw(&Rectangle::new([(x, top + k), (x + BAR_W, top + k + 1)], c.filled()))?;
    }
    area.draw(&Rectangle::new([(x, top), (x + BAR_W, top + height)], BLACK.stroke_width(1)))?;
    let style = text(17, HPos::Left, VPos::Center);
    for i in 0..=4 {
        let f = i as f32 / 4.0;
        let y = top + ((1.0 - f) * (height - 1) as f32) as i32;
        area.draw(&PathElement::new(vec![(x + BAR_W, y), (x + BAR_W + 5, y)], BLACK.stroke_width(1)))?;
        area.draw_text(&format!("{:.2}", lo + f * (hi - lo)), &style, (x + BAR_W + 8, y))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn range_and_colours_survive_bad_values() {
        let scene = Scene {
            adjacency_history: vec![vec![0.1, f32::NAN, 0.6]],
            adjacency_future: vec![vec![f32::INFINITY, 0.3]],
            ..Scene::default()
        };
        assert_eq!(value_range(&scene), (0.0, 0.6));
        assert_eq!(value_range(&Scene::default()), (0.0, 1.0));
        assert_eq!(colour(f32::NAN, (0.0, 1.0)), NO_DATA);
        assert_eq!(colour(2.0, (0.0, 1.0)), ViridisRGB::get_color(1.0));
        assert_ne!(colour(0.0, (0.0, 1.0)), colour(1.0, (0.0, 1.0)));
    }

    #[test]
    fn labels_follow_the_slot_order() {
        assert_eq!(labels(9, true)[0], "T");
        assert_eq!(labels(9, false)[8], "RF");
        assert_eq!(labels(1, true), vec!["T"]);
        assert_eq!(labels(3, false), vec!["0", "1", "2"]);
    }
}
