//! SVG report plot (plotters, SVG backend: no fonts or system libraries needed): top view (x–y)
//! of the ground truth and every aligned estimate on the left, APE translation error over time
//! on the right. The SVG text is deterministic for the same input.

use super::EvalResult;
use crate::{Error, Result};
use plotters::prelude::*;
use std::path::Path;

const PALETTE: [RGBColor; 6] = [
    RGBColor(214, 39, 40),
    RGBColor(31, 119, 180),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

fn plot_error(e: impl std::fmt::Display) -> Error {
    Error::Eval(format!("plot: {e}"))
}

/// Bounds `(min, max)` of `values`, padded by 5 % (and at least 1 mm).
fn padded_range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-3);
    (lo - pad, hi + pad)
}

/// The two axes of the "top view": the ground-truth axis with the smallest extent is dropped
/// (z for most robots, y for KITTI's camera frame, which points down).
fn view_axes(results: &[EvalResult]) -> (usize, usize) {
    let extent = |k: usize| {
        let (lo, hi) = padded_range(
            results
                .iter()
                .flat_map(|r| r.series.gt_xyz.iter().map(move |p| p[k])),
        );
        hi - lo
    };
    let e = [extent(0), extent(1), extent(2)];
    if e[2] <= e[0] && e[2] <= e[1] {
        (0, 1)
    } else if e[1] <= e[0] {
        (0, 2)
    } else {
        (1, 2)
    }
}

/// Square bounds on the view axes so the top view is not distorted.
fn square_xy(results: &[EvalResult], (a, b): (usize, usize)) -> ((f64, f64), (f64, f64)) {
    let all = || {
        results
            .iter()
            .flat_map(|r| r.series.gt_xyz.iter().chain(&r.series.est_xyz))
    };
    let (x0, x1) = padded_range(all().map(|p| p[a]));
    let (y0, y1) = padded_range(all().map(|p| p[b]));
    let half = (x1 - x0).max(y1 - y0) / 2.0;
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    ((cx - half, cx + half), (cy - half, cy + half))
}

type Area<'a> = DrawingArea<SVGBackend<'a>, plotters::coord::Shift>;

fn draw_top_view(area: &Area<'_>, results: &[EvalResult]) -> Result<()> {
    let (a, b) = view_axes(results);
    let names = ["x [m]", "y [m]", "z [m]"];
    let ((x0, x1), (y0, y1)) = square_xy(results, (a, b));
    let mut chart = ChartBuilder::on(area)
        .caption("top view (aligned)", ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(55)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(plot_error)?;
    chart
        .configure_mesh()
        .x_desc(names[a])
        .y_desc(names[b])
        .draw()
        .map_err(plot_error)?;
    if let Some(first) = results.first() {
        let gt = first.series.gt_xyz.iter().map(|p| (p[a], p[b]));
        chart
            .draw_series(LineSeries::new(gt, BLACK.stroke_width(2)))
            .map_err(plot_error)?
            .label("ground truth")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
    }
    for (i, r) in results.iter().enumerate() {
        let color = PALETTE[i % PALETTE.len()];
        let est = r.series.est_xyz.iter().map(move |p| (p[a], p[b]));
        chart
            .draw_series(LineSeries::new(est, color.stroke_width(1)))
            .map_err(plot_error)?
            .label(r.est.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(plot_error)
}

fn draw_error(area: &Area<'_>, results: &[EvalResult]) -> Result<()> {
    let xs = || results.iter().flat_map(|r| r.series.x.iter().copied());
    let (x0, x1) = padded_range(xs());
    let (_, e1) = padded_range(
        results
            .iter()
            .flat_map(|r| r.series.ape_trans_m.iter().copied()),
    );
    let is_time = results.iter().all(|r| r.series.x_is_time);
    let mut chart = ChartBuilder::on(area)
        .caption("APE translation", ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(55)
        .build_cartesian_2d(x0..x1, 0.0..e1)
        .map_err(plot_error)?;
    chart
        .configure_mesh()
        .x_desc(if is_time {
            "time since start [s]"
        } else {
            "pose index"
        })
        .y_desc("error [m]")
        .draw()
        .map_err(plot_error)?;
    for (i, r) in results.iter().enumerate() {
        let color = PALETTE[i % PALETTE.len()];
        let pts = r
            .series
            .x
            .iter()
            .copied()
            .zip(r.series.ape_trans_m.iter().copied());
        chart
            .draw_series(LineSeries::new(pts, color.stroke_width(1)))
            .map_err(plot_error)?;
    }
    Ok(())
}

/// Renders the plot of `results` (which share one ground truth) as SVG text.
pub fn render_svg(results: &[EvalResult]) -> Result<String> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (1400, 650)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_error)?;
        let (left, right) = root.split_horizontally(650);
        draw_top_view(&left, results)?;
        draw_error(&right, results)?;
        root.present().map_err(plot_error)?;
    }
    Ok(svg)
}

/// Writes the plot to `path` (atomically).
pub fn write_svg(path: &Path, results: &[EvalResult]) -> Result<()> {
    let svg = render_svg(results)?;
    crate::output::atomic::write_bytes(path, svg.as_bytes())
}
