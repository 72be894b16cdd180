//! The weight-function heat map.

use super::*;

/// Number of cells per axis of the heat map.
pub(super) const HEAT_CELLS: usize = 100;

/// Fig. 2: heat map of the weight `w(cv_obs, cv_div)` over the unit square.
///
/// The square is divided into 100 × 100 cells; each cell is coloured (viridis) by
/// `weight` evaluated at its centre, with CV_obs on the x axis and CV_div on the y axis.
/// A colour bar on the right maps colours to weights, labelled with the minimum and
/// maximum sampled weight and three evenly spaced values between them.
///
/// Fails with [`PlotError::NonFinite`] if `weight` returns NaN or ±∞ anywhere.
pub fn weight_heatmap(
    path: &Path,
    weight: impl Fn(f64, f64) -> f64,
    title: &str,
) -> Result<(), PlotError> {
    let n = HEAT_CELLS;
    let mut cells = vec![0.0; n * n]; // index: j * n + i, i along CV_obs, j along CV_div
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for j in 0..n {
        let d = (j as f64 + 0.5) / n as f64;
        for i in 0..n {
            let o = (i as f64 + 0.5) / n as f64;
            let w = weight(o, d);
            if !w.is_finite() {
                return Err(PlotError::NonFinite(format!(
                    "weight({o:.3}, {d:.3}) = {w} (CV_obs = {o:.3}, CV_div = {d:.3})"
                )));
            }
            lo = lo.min(w);
            hi = hi.max(w);
            cells[j * n + i] = w;
        }
    }
    let span = hi - lo;
    let norm = |w: f64| if span > 0.0 { (w - lo) / span } else { 0.5 };

    render_svg(path, (760, 640), |root| {
        let body = draw_title(root, title)?;
        let (bw, _) = body.dim_in_pixel();
        let (main, bar_area) = body.split_horizontally(bw as i32 - 150);

        let mut chart = ChartBuilder::on(&main)
            .margin_left(10)
            .margin_right(10)
            .margin_top(6)
            .margin_bottom(10)
            .x_label_area_size(56)
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..1.0, 0.0..1.0)?;

        let step = 1.0 / n as f64;
        chart.draw_series((0..n * n).map(|k| {
            let (i, j) = (k % n, k / n);
            let (x0, y0) = (i as f64 * step, j as f64 * step);
            Rectangle::new(
                [(x0, y0), (x0 + step, y0 + step)],
                viridis(norm(cells[k])).filled(),
            )
        }))?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc("CV_obs (observed variation)")
            .y_desc("CV_div (inherent diversity)")
            .axis_desc_style(font(LABEL_PX))
            .label_style(font(TICK_PX))
            .x_labels(6)
            .y_labels(6)
            .x_label_formatter(&|v| format!("{v:.1}"))
            .y_label_formatter(&|v| format!("{v:.1}"))
            .draw()?;
        // Frame around the map.
        chart.draw_series(std::iter::once(Rectangle::new(
            [(0.0, 0.0), (1.0, 1.0)],
            BLACK.stroke_width(1),
        )))?;

        // Colour bar, aligned with the plotting area of the map.
        let (_, py) = chart.plotting_area().get_pixel_range();
        let (bx0, _) = bar_area.get_base_pixel();
        let x0 = bx0 + 20;
        let x1 = x0 + 22;
        let (top, bottom) = (py.start, py.end - 1);
        let h = (bottom - top).max(1);
        for y in top..bottom {
            let t = (bottom - y) as f64 / h as f64;
            root.draw(&Rectangle::new([(x0, y), (x1, y + 1)], viridis(t).filled()))?;
        }
        root.draw(&Rectangle::new(
            [(x0, top), (x1, bottom)],
            BLACK.stroke_width(1),
        ))?;
        for k in 0..=4 {
            let f = k as f64 / 4.0;
            let y = bottom - (f * h as f64).round() as i32;
            let v = lo + f * span;
            root.draw(&PathElement::new(
                vec![(x1, y), (x1 + 5, y)],
                BLACK.stroke_width(1),
            ))?;
            let label = match k {
                0 => format!("{} (min)", fmt_tick(v, span)),
                4 => format!("{} (max)", fmt_tick(v, span)),
                _ => fmt_tick(v, span),
            };
            root.draw(&Text::new(
                label,
                (x1 + 8, y),
                font(TICK_PX).pos(Pos::new(HPos::Left, VPos::Center)),
            ))?;
        }
        root.draw(&Text::new(
            "weight w".to_string(),
            ((x0 + x1) / 2, top - 12),
            font(TICK_PX).pos(Pos::new(HPos::Center, VPos::Bottom)),
        ))?;
        Ok(())
    })
}

// ---------------------------------------------------------------------------------------
// Fig. 3: box plots with significance brackets
// ---------------------------------------------------------------------------------------
