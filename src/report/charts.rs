//! The report's charts, drawn with `plotters` into SVG (text stays text: no font files, and
//! the same bytes on every machine).

use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use super::ReportError;
use super::seeds::Curve;
use crate::stats::{Estimate, OverSeeds};

/// What the per-place charts show of one episode: its place (its maze, its house), whether it
/// succeeded and its length.
#[derive(Clone, Copy, Debug)]
pub(super) struct Outcome {
    /// The place's index.
    pub place: i64,
    /// Success.
    pub success: bool,
    /// Steps.
    pub length: i64,
}

/// Chart size, pixels.
const SIZE: (u32, u32) = (1000, 300);
/// One colour per run, in order (Tableau 10).
const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

/// A chart of f64 on f64, as every chart here is.
type Chart<'a, 'b> = ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// An SVG chart of `size` pixels captioned `title` (at `font` pixels) over the axes `x` and
/// `y`, its value labels `y_area` pixels wide, drawn by `draw`, with the series' legend at
/// `legend_at` where there is one.
fn svg_chart(
    size: (u32, u32),
    (title, font): (&str, u32),
    y_area: u32,
    (x, y): (std::ops::Range<f64>, std::ops::Range<f64>),
    legend_at: Option<SeriesLabelPosition>,
    draw: impl FnOnce(&mut Chart<'_, '_>) -> Result<(), ReportError>,
) -> Result<String, ReportError> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        root.fill(&WHITE).map_err(chart_error)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", font))
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(y_area)
            .build_cartesian_2d(x, y)
            .map_err(chart_error)?;
        draw(&mut chart)?;
        if let Some(position) = legend_at {
            legend(&mut chart, position)?;
        }
        root.present().map_err(chart_error)?;
    }
    Ok(svg)
}

/// The series' legend at `position`, on a light box.
fn legend<'b>(chart: &mut Chart<'b, 'b>, position: SeriesLabelPosition) -> Result<(), ReportError> {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(position)
        .draw()
        .map_err(chart_error)
}

fn chart_error(e: impl std::fmt::Display) -> ReportError {
    ReportError::Options(format!("drawing a chart: {e}"))
}

/// The largest place index among the runs, plus one.
fn place_count(series: &[(String, Vec<Outcome>)]) -> u32 {
    series.iter().flat_map(|(_, rows)| rows.iter().map(|r| r.place.max(0) as u32 + 1)).max().unwrap_or(1)
}

/// Success rate per place (`place`: maze, house) over the runs of one test set (bars; a single
/// run of one episode per place shows 0 or 1).
pub(super) fn success_per_place(
    testset: &str,
    place: &str,
    series: &[(String, Vec<Outcome>)],
) -> Result<String, ReportError> {
    let n = place_count(series);
    let mut hits = vec![(0u32, 0u32); n as usize];
    for (_, rows) in series {
        for r in rows {
            let slot = &mut hits[r.place.max(0) as usize];
            slot.0 += u32::from(r.success);
            slot.1 += 1;
        }
    }
    let caption = format!("{testset}: success rate per {place} ({} run(s))", series.len());
    svg_chart(SIZE, (&caption, 18), 45, (-0.5f64..f64::from(n) - 0.5, 0f64..1.05f64), None, |chart| {
        chart
            .configure_mesh()
            .x_desc(place)
            .y_desc("success rate")
            .disable_x_mesh()
            .x_labels(11)
            .x_label_formatter(&|v| format!("{v:.0}"))
            .draw()
            .map_err(chart_error)?;
        // Bars drawn in place order (plotters' Histogram groups through a hash map, whose order
        // would change the SVG's bytes from run to run).
        let bars = hits.iter().enumerate().filter(|(_, h)| h.1 > 0).map(|(k, h)| {
            let (x, rate) = (k as f64, f64::from(h.0) / f64::from(h.1));
            Rectangle::new([(x - 0.4, 0.0), (x + 0.4, rate)], PALETTE[2].filled())
        });
        chart.draw_series(bars).map_err(chart_error)?;
        Ok(())
    })
}

/// Steps per episode per place, one colour per run; successes filled, failures hollow.
pub(super) fn spe_per_place(
    testset: &str,
    place: &str,
    series: &[(String, Vec<Outcome>)],
) -> Result<String, ReportError> {
    let n = place_count(series);
    let top = series.iter().flat_map(|(_, rows)| rows.iter().map(|r| r.length)).max().unwrap_or(1).max(1) as f64;
    svg_chart(
        SIZE,
        (&format!("{testset}: steps per episode per {place} (filled: success)"), 18),
        45,
        (-0.5f64..f64::from(n) - 0.5, 0f64..top * 1.05),
        Some(SeriesLabelPosition::UpperRight),
        |chart| {
            chart
                .configure_mesh()
                .x_desc(place)
                .y_desc("steps")
                .disable_x_mesh()
                .x_labels(11)
                .x_label_formatter(&|v| format!("{v:.0}"))
                .y_label_formatter(&|v| format!("{v:.0}"))
                .draw()
                .map_err(chart_error)?;
            for (i, (name, rows)) in series.iter().enumerate() {
                let color = PALETTE[i % PALETTE.len()];
                let points = rows.iter().map(|r| {
                    let style = if r.success { color.filled() } else { color.stroke_width(1) };
                    Circle::new((r.place as f64, r.length as f64), 3, style)
                });
                chart
                    .draw_series(points)
                    .map_err(chart_error)?
                    .label(name.clone())
                    .legend(move |(x, y)| Circle::new((x, y), 4, color.filled()));
            }
            Ok(())
        },
    )
}

/// Learning curves against env steps, one per training run or seed group (a group's band shaded
/// behind its line).
pub(super) fn learning_curve(title: &str, y_label: &str, curves: &[Curve]) -> Result<String, ReportError> {
    let x_max = curves.iter().flat_map(|c| c.line.iter().map(|q| q.0)).fold(1.0f64, f64::max);
    let values = curves.iter().flat_map(|c| c.line.iter().map(|q| q.1).chain(c.band.iter().flat_map(|b| [b.1, b.2])));
    let (lo, hi) =
        values.filter(|v| v.is_finite()).fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    let (lo, hi) = if lo.is_finite() && hi > lo { (lo, hi) } else { (lo.min(0.0), lo.max(0.0) + 1.0) };
    let pad = (hi - lo) * 0.05;
    svg_chart(
        (480, 280),
        (title, 16),
        50,
        (0f64..x_max, (lo - pad)..(hi + pad)),
        Some(SeriesLabelPosition::LowerRight),
        |chart| {
            chart
                .configure_mesh()
                .x_desc("env steps")
                .y_desc(y_label)
                .x_labels(5)
                .x_label_formatter(&|v| format!("{v:.0}"))
                .draw()
                .map_err(chart_error)?;
            for (i, curve) in curves.iter().enumerate() {
                let color = PALETTE[i % PALETTE.len()];
                if !curve.band.is_empty() {
                    chart.draw_series(std::iter::once(band(&curve.band, color))).map_err(chart_error)?;
                }
                chart
                    .draw_series(LineSeries::new(
                        curve.line.iter().copied().filter(|p| p.1.is_finite()),
                        color.stroke_width(2),
                    ))
                    .map_err(chart_error)?
                    .label(curve.name.clone())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 15, y)], color.stroke_width(2)));
            }
            Ok(())
        },
    )
}

/// A band `(x, low, high)` as a shaded polygon: along its low ends, back along its high ends.
fn band(points: &[(f64, f64, f64)], color: RGBColor) -> Polygon<(f64, f64)> {
    let outline: Vec<(f64, f64)> =
        points.iter().map(|p| (p.0, p.1)).chain(points.iter().rev().map(|p| (p.0, p.2))).collect();
    Polygon::new(outline, color.mix(0.2).filled())
}

/// Each seed group's scores (`groups`: name and its measure over seeds) as rliable's interval
/// estimates: every seed a dot, the interquartile mean a bar across, its 95 % interval a line.
pub(super) fn scores_over_seeds(
    title: &str,
    y_label: &str,
    groups: &[(String, &OverSeeds)],
) -> Result<String, ReportError> {
    let top = groups.iter().flat_map(|(_, m)| m.per_seed.iter().copied().chain([m.high])).fold(1.0f64, f64::max);
    let n = groups.len().max(1) as f64;
    svg_chart((640, 300), (title, 16), 50, (-0.5f64..n - 0.5, 0f64..top * 1.05), None, |chart| {
        chart
            .configure_mesh()
            .x_desc("seed group (dots: seeds; bar: IQM; line: 95 % interval)")
            .y_desc(y_label)
            .disable_x_mesh()
            .x_labels(groups.len().max(1))
            .x_label_formatter(&|v| {
                let k = v.round();
                if (v - k).abs() < 1e-6 && k >= 0.0 {
                    groups.get(k as usize).map_or_else(String::new, |g| g.0.clone())
                } else {
                    String::new()
                }
            })
            .draw()
            .map_err(chart_error)?;
        for (i, (_, m)) in groups.iter().enumerate() {
            let (x, color) = (i as f64, PALETTE[i % PALETTE.len()]);
            let spread = m.per_seed.len().max(2) as f64 - 1.0;
            let dots = m
                .per_seed
                .iter()
                .enumerate()
                .map(move |(k, &v)| Circle::new((x - 0.15 + 0.3 * k as f64 / spread, v), 4, color.filled()));
            chart.draw_series(dots).map_err(chart_error)?;
            chart
                .draw_series([
                    PathElement::new(vec![(x + 0.25, m.low), (x + 0.25, m.high)], color.stroke_width(2)),
                    PathElement::new(vec![(x + 0.18, m.iqm), (x + 0.32, m.iqm)], BLACK.stroke_width(3)),
                ])
                .map_err(chart_error)?;
        }
        Ok(())
    })
}

/// Performance profiles: per seed group, the fraction of its runs scoring above each threshold,
/// with the 95 % band (`profiles`: name and threshold with its estimate).
pub(super) fn performance_profile(
    title: &str,
    x_label: &str,
    profiles: &[(String, Vec<(f64, Estimate)>)],
) -> Result<String, ReportError> {
    svg_chart((480, 300), (title, 16), 50, (0f64..1f64, 0f64..1.05f64), Some(SeriesLabelPosition::LowerLeft), |chart| {
        chart.configure_mesh().x_desc(x_label).y_desc("fraction of runs above").draw().map_err(chart_error)?;
        for (i, (name, points)) in profiles.iter().enumerate() {
            let color = PALETTE[i % PALETTE.len()];
            let shaded: Vec<(f64, f64, f64)> = points.iter().map(|(t, e)| (*t, e.low, e.high)).collect();
            chart.draw_series(std::iter::once(band(&shaded, color))).map_err(chart_error)?;
            chart
                .draw_series(LineSeries::new(points.iter().map(|(t, e)| (*t, e.value)), color.stroke_width(2)))
                .map_err(chart_error)?
                .label(name.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 15, y)], color.stroke_width(2)));
        }
        Ok(())
    })
}
