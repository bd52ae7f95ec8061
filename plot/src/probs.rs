//! Panels (b) and (c): intention probabilities over the horizon, like the paper's Figure 11.

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};

use crate::layout::{legend, text, Area, DrawResult, Entry};
use crate::{segments, tick, usable, Scene};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Panel {
    Lateral,
    Longitudinal,
}

const LEGEND_W: u32 = 150;

impl Panel {
    fn title(self) -> &'static str {
        match self {
            Panel::Lateral => "lateral intention",
            Panel::Longitudinal => "longitudinal intention",
        }
    }

    fn classes(self) -> [(&'static str, RGBColor); 3] {
        match self {
            Panel::Lateral => [
                ("keep", RGBColor(31, 119, 180)),
                ("left", RGBColor(255, 127, 14)),
                ("right", RGBColor(148, 103, 189)),
            ],
            Panel::Longitudinal => [
                ("constant", RGBColor(31, 119, 180)),
                ("accelerate", RGBColor(44, 160, 44)),
                ("decelerate", RGBColor(214, 39, 40)),
            ],
        }
    }

    fn values(self, scene: &Scene) -> &[[f32; 3]] {
        match self {
            Panel::Lateral => &scene.lateral,
            Panel::Longitudinal => &scene.longitudinal,
        }
    }
}

/// Time of future step `k` (step T + 1 + k): `(k + 1) dt`, or the step number itself when
/// dt is not a usable positive number.
fn time_axis(dt: f32) -> (f32, &'static str) {
    if usable(dt) && dt > 0.0 {
        (dt, "time after T (s)")
    } else {
        (1.0, "future step")
    }
}

pub(crate) fn draw<DB: DrawingBackend>(
    area: &Area<DB>,
    scene: &Scene,
    panel: Panel,
    letter: char,
) -> DrawResult<DB> {
    let (w, _) = area.dim_in_pixel();
    let (plot_area, legend_area) = area.split_horizontally(w.saturating_sub(LEGEND_W));
    let values = panel.values(scene);
    let (dt, x_desc) = time_axis(scene.dt);
    let x1 = (values.len().max(1) as f32 * dt).max(dt);
    let (y0, y1) = y_range(values);
    let mut chart = ChartBuilder::on(&plot_area)
        .caption(format!("({letter}) {}", panel.title()), text(26, HPos::Center, VPos::Top))
        .margin(12)
        .x_label_area_size(6 + 50)
        .y_label_area_size(64)
        .build_cartesian_2d(0f32..x1, y0..y1)?;
    chart
        .configure_mesh()
        .light_line_style(TRANSPARENT)
        .bold_line_style(RGBColor(232, 232, 232))
        .y_labels(6)
        .x_label_formatter(&|v| tick(*v))
        .y_label_formatter(&|v| tick(*v))
        .x_desc(x_desc)
        .y_desc("probability")
        .label_style(text(19, HPos::Center, VPos::Center))
        .axis_desc_style(text(21, HPos::Center, VPos::Center))
        .draw()?;
    let mut entries = Vec::new();
    for (class, (name, colour)) in panel.classes().into_iter().enumerate() {
        let points: Vec<[f32; 2]> =
            values.iter().enumerate().map(|(k, v)| [(k + 1) as f32 * dt, v[class]]).collect();
        for run in segments(&points) {
            chart.draw_series(LineSeries::new(run, colour.stroke_width(3)))?;
        }
        entries.push(Entry { style: colour.stroke_width(3), dashed: false, label: name.to_string() });
    }
    legend(&legend_area, &entries, (4, 80))
}

/// [0, 1] with a little room, widened if some value lies outside (so nothing is cut off).
fn y_range(values: &[[f32; 3]]) -> (f32, f32) {
    let finite = values.iter().flatten().copied().filter(|v| usable(*v));
    let (lo, hi) = finite.fold((0.0f32, 1.0f32), |(lo, hi), v| (lo.min(v), hi.max(v)));
    let pad = (hi - lo) * 0.04;
    (lo - pad, hi + pad)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn y_range_is_unit_unless_data_says_otherwise() {
        assert_eq!(y_range(&[]), (-0.04, 1.04));
        let (lo, hi) = y_range(&[[0.2, f32::NAN, 1.5]]);
        assert!(lo < 0.0 && hi > 1.5);
        assert_eq!(time_axis(f32::NAN).0, 1.0);
        assert_eq!(time_axis(0.2).0, 0.2);
    }
}
