//! The figure's rows: title, road (always), intentions and heatmaps (when there is data),
//! panel letters in reading order; plus the legend and text helpers every panel shares.

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::{heatmap, probs, road, Scene, FONT};

const TITLE_H: u32 = 56;
const ROAD_H: u32 = 560;
const PROBS_H: u32 = 380;
const HEATMAP_H: u32 = 520;
/// Row height for heatmaps of at most [`SHORT_ROWS`] rows (the daemon's 1 x 9 interaction rows):
/// square cells leave the rest of a full row empty.
const HEATMAP_SHORT_H: u32 = 300;
const SHORT_ROWS: usize = 2;

pub(crate) type Area<DB> = DrawingArea<DB, Shift>;
pub(crate) type DrawResult<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

/// Which lower panels have data.
struct Parts {
    title: bool,
    probs: Vec<probs::Panel>,
    heatmaps: Vec<heatmap::Panel>,
}

fn parts(scene: &Scene) -> Parts {
    let mut probs = Vec::new();
    if !scene.lateral.is_empty() {
        probs.push(probs::Panel::Lateral);
    }
    if !scene.longitudinal.is_empty() {
        probs.push(probs::Panel::Longitudinal);
    }
    let mut heatmaps = Vec::new();
    if heatmap::has_cells(&scene.adjacency_history) {
        heatmaps.push(heatmap::Panel::History);
    }
    if heatmap::has_cells(&scene.adjacency_future) {
        heatmaps.push(heatmap::Panel::Future);
    }
    Parts { title: !scene.title.trim().is_empty(), probs, heatmaps }
}

/// Figure height for the parts the scene has.
pub(crate) fn height(scene: &Scene) -> u32 {
    let p = parts(scene);
    let rows = [(p.title, TITLE_H), (true, ROAD_H), (!p.probs.is_empty(), PROBS_H)];
    let rows = rows.into_iter().chain([(!p.heatmaps.is_empty(), heatmap_height(scene))]);
    rows.filter(|(on, _)| *on).map(|(_, h)| h).sum()
}

pub(crate) fn draw<DB: DrawingBackend>(root: &Area<DB>, scene: &Scene) -> DrawResult<DB>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let p = parts(scene);
    let mut rest = root.clone();
    if p.title {
        let (top, below) = rest.split_vertically(TITLE_H);
        let (w, h) = top.dim_in_pixel();
        top.draw_text(&scene.title, &text(32, HPos::Center, VPos::Center), (w as i32 / 2, h as i32 / 2))?;
        rest = below;
    }
    let (road_area, below) = rest.split_vertically(ROAD_H);
    let mut letters = "abcdefgh".chars();
    road::draw(&road_area, scene, letters.next().unwrap_or('a'))?;
    rest = below;
    if !p.probs.is_empty() {
        let (row, below) = rest.split_vertically(PROBS_H);
        for (area, panel) in columns(&row, p.probs.len()).iter().zip(&p.probs) {
            probs::draw(area, scene, *panel, letters.next().unwrap_or('?'))?;
        }
        rest = below;
    }
    if !p.heatmaps.is_empty() {
        let range = heatmap::value_range(scene);
        for (area, panel) in columns(&rest, p.heatmaps.len()).iter().zip(&p.heatmaps) {
            heatmap::draw(area, scene, *panel, range, letters.next().unwrap_or('?'))?;
        }
    }
    Ok(())
}

fn heatmap_height(scene: &Scene) -> u32 {
    let rows = scene.adjacency_history.len().max(scene.adjacency_future.len());
    if rows <= SHORT_ROWS {
        HEATMAP_SHORT_H
    } else {
        HEATMAP_H
    }
}

/// `n` equal columns of an area.
fn columns<DB: DrawingBackend>(area: &Area<DB>, n: usize) -> Vec<Area<DB>> {
    area.split_evenly((1, n.max(1)))
}

/// A text style of the figure's font.
pub(crate) fn text(size: u32, h: HPos, v: VPos) -> TextStyle<'static> {
    (FONT, size).into_font().color(&BLACK).pos(Pos::new(h, v))
}

/// One legend line: a short stroke in the series' style and its label (may contain `\n`).
pub(crate) struct Entry {
    pub style: ShapeStyle,
    pub dashed: bool,
    pub label: String,
}

const LEGEND_FONT: u32 = 20;
const LEGEND_LINE: i32 = 26;

/// Draws entries top to bottom from `(x, y)` in the area's pixels.
pub(crate) fn legend<DB: DrawingBackend>(
    area: &Area<DB>,
    entries: &[Entry],
    (x, mut y): (i32, i32),
) -> DrawResult<DB> {
    let style = text(LEGEND_FONT, HPos::Left, VPos::Center);
    for e in entries {
        let sample = if e.dashed { vec![(x, y), (x + 10, y)] } else { vec![(x, y), (x + 36, y)] };
        area.draw(&PathElement::new(sample, e.style))?;
        if e.dashed {
            area.draw(&PathElement::new(vec![(x + 18, y), (x + 36, y)], e.style))?;
        }
        for line in e.label.lines() {
            area.draw_text(line, &style, (x + 46, y))?;
            y += LEGEND_LINE;
        }
        y += 4;
    }
    Ok(())
}
