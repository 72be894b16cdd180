//! Line plots (accuracy against N, top-k curves).

use super::*;

/// Most x / y tick labels on a line plot.
const LINE_X_LABELS: usize = 10;
const LINE_Y_LABELS: usize = 8;

/// A line plot: one polyline with point markers per `(name, points)` series, a legend of
/// the names above the plot, and axes labelled `x_label` / `y_label`.
///
/// Points are joined in the order given (sort them by x beforehand for a function plot).
/// Series get distinct colours and marker shapes (circle, square, triangle, diamond). The x
/// range is the data range with a small margin; the y range is `y_range` if given (data
/// outside it is clipped) and otherwise the data range with a 5% margin.
///
/// Errors: no series or a series without points ([`PlotError::Empty`]); a non-finite
/// coordinate or `y_range` bound ([`PlotError::NonFinite`]); `y_range` with `lo >= hi`
/// ([`PlotError::Invalid`]).
pub fn line_plot(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[(String, Vec<(f64, f64)>)],
    y_range: Option<(f64, f64)>,
) -> Result<(), PlotError> {
    if series.is_empty() {
        return Err(PlotError::Empty("line plot has no series".into()));
    }
    let (mut xlo, mut xhi) = (f64::INFINITY, f64::NEG_INFINITY);
    let (mut ylo, mut yhi) = (f64::INFINITY, f64::NEG_INFINITY);
    for (name, pts) in series {
        if pts.is_empty() {
            return Err(PlotError::Empty(format!("series {name:?} has no points")));
        }
        for &(x, y) in pts {
            if !x.is_finite() || !y.is_finite() {
                return Err(PlotError::NonFinite(format!(
                    "point ({x}, {y}) of series {name:?}"
                )));
            }
            xlo = xlo.min(x);
            xhi = xhi.max(x);
            ylo = ylo.min(y);
            yhi = yhi.max(y);
        }
    }
    let (xlo, xhi) = padded(xlo, xhi, 0.04);
    let (ylo, yhi) = match y_range {
        Some((lo, hi)) => {
            if !lo.is_finite() || !hi.is_finite() {
                return Err(PlotError::NonFinite(format!("y_range ({lo}, {hi})")));
            }
            if lo >= hi {
                return Err(PlotError::Invalid(format!(
                    "y_range ({lo}, {hi}) is empty: lo must be < hi"
                )));
            }
            (lo, hi)
        }
        None => padded(ylo, yhi, 0.05),
    };

    let legend: Vec<LegendEntry> = series
        .iter()
        .enumerate()
        .map(|(i, (n, _))| LegendEntry {
            label: n.clone(),
            color: palette(i),
            swatch: Swatch::Line(i),
        })
        .collect();

    render_svg(path, (800, 540), |root| {
        let body = draw_title(root, title)?;
        let body = draw_legend(&body, &legend)?;
        let x_dec = axis_decimals(xlo, xhi, LINE_X_LABELS);
        let y_dec = axis_decimals(ylo, yhi, LINE_Y_LABELS);
        let mut chart = ChartBuilder::on(&body)
            .margin_left(10)
            .margin_right(24)
            .margin_top(8)
            .margin_bottom(8)
            .x_label_area_size(52)
            .y_label_area_size(76)
            .build_cartesian_2d(xlo..xhi, ylo..yhi)?;
        chart
            .configure_mesh()
            .bold_line_style(BLACK.mix(0.12))
            .light_line_style(TRANSPARENT)
            .x_desc(x_label)
            .y_desc(y_label)
            .axis_desc_style(font(LABEL_PX))
            .label_style(font(TICK_PX))
            .x_labels(LINE_X_LABELS)
            .y_labels(LINE_Y_LABELS)
            .x_label_formatter(&|v| fmt_fixed(*v, x_dec))
            .y_label_formatter(&|v| fmt_fixed(*v, y_dec))
            .draw()?;

        let (px, py) = chart.plotting_area().get_pixel_range();
        for (i, (_, pts)) in series.iter().enumerate() {
            let colour = palette(i);
            chart.draw_series(
                clipped_runs(pts, ylo, yhi)
                    .into_iter()
                    .map(|run| PathElement::new(run, colour.stroke_width(2))),
            )?;
            // Markers are drawn in absolute pixels on the root; skip those outside the plot.
            for p in pts {
                let at = chart.backend_coord(p);
                if px.contains(&at.0) && py.contains(&at.1) {
                    draw_marker(root, at, i, colour)?;
                }
            }
        }
        Ok(())
    })
}

/// The polyline through `pts` clipped to the band `ylo <= y <= yhi`, as the runs of
/// connected pieces that remain (segments leaving the band are cut at its edge rather than
/// flattened onto it, as plotters would do).
pub(super) fn clipped_runs(pts: &[(f64, f64)], ylo: f64, yhi: f64) -> Vec<Vec<(f64, f64)>> {
    let inside = |y: f64| (ylo..=yhi).contains(&y);
    let mut runs: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut current: Vec<(f64, f64)> = Vec::new();
    if let [p] = pts {
        if inside(p.1) {
            runs.push(vec![*p]);
        }
        return runs;
    }
    for w in pts.windows(2) {
        let ((x0, y0), (x1, y1)) = (w[0], w[1]);
        // Parametric clip of y0 + t (y1 - y0) to [ylo, yhi], t in [0, 1].
        let (mut t0, mut t1) = (0.0f64, 1.0f64);
        let dy = y1 - y0;
        if dy == 0.0 {
            if !inside(y0) {
                t0 = 1.0;
                t1 = 0.0;
            }
        } else {
            let (ta, tb) = ((ylo - y0) / dy, (yhi - y0) / dy);
            t0 = t0.max(ta.min(tb));
            t1 = t1.min(ta.max(tb));
        }
        if t0 > t1 {
            if !current.is_empty() {
                runs.push(std::mem::take(&mut current));
            }
            continue;
        }
        let at = |t: f64| (x0 + t * (x1 - x0), y0 + t * dy);
        if t0 > 0.0 && !current.is_empty() {
            runs.push(std::mem::take(&mut current));
        }
        if current.is_empty() {
            current.push(at(t0));
        }
        current.push(at(t1));
        if t1 < 1.0 {
            runs.push(std::mem::take(&mut current));
        }
    }
    if !current.is_empty() {
        runs.push(current);
    }
    runs
}

/// `(lo, hi)` widened by `frac` of its span on each side; a degenerate range is widened to a
/// unit-ish interval around its value.
fn padded(lo: f64, hi: f64, frac: f64) -> (f64, f64) {
    if hi > lo {
        let pad = (hi - lo) * frac;
        (lo - pad, hi + pad)
    } else {
        let pad = (lo.abs() * 0.1).max(0.5);
        (lo - pad, hi + pad)
    }
}
