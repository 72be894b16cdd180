//! SVG figures for the study: the weight heat map (Fig. 2), per-task box plots with
//! significance brackets (Fig. 3) and line plots (ordering accuracy vs. N, FIFA score and
//! solve time vs. top-k).
//!
//! Everything is drawn with `plotters`' SVG backend only: no font files or system font
//! libraries are needed, text is emitted as SVG `<text>` elements (sans-serif) and laid out
//! with a width estimate. Each figure is rendered into memory first and then written to
//! `path` in one go, so a failed render never leaves a half-written file behind and file
//! system problems surface as [`PlotError::Io`].
//!
//! Inputs are validated before anything is drawn: empty inputs give [`PlotError::Empty`],
//! NaN or infinite values give [`PlotError::NonFinite`], and inconsistent arguments (a
//! significance mark naming a series that does not exist, an inverted `y_range`, ...) give
//! [`PlotError::Invalid`].

use std::path::Path;

use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint, Ranged};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// Errors from drawing a figure.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// An input that must not be empty was empty (no series, a series without values, ...).
    #[error("empty input: {0}")]
    Empty(String),
    /// An input value was NaN or infinite.
    #[error("non-finite value: {0}")]
    NonFinite(String),
    /// Arguments that do not fit together (bad index, inverted range, p-value outside [0, 1]).
    #[error("invalid input: {0}")]
    Invalid(String),
    /// The drawing backend failed; the message is plotters' error, rendered as text.
    #[error("drawing failed: {0}")]
    Drawing(String),
    /// Writing the SVG file failed.
    #[error("cannot write figure: {0}")]
    Io(#[from] std::io::Error),
}

impl<E: std::error::Error + Send + Sync> From<DrawingAreaErrorKind<E>> for PlotError {
    fn from(e: DrawingAreaErrorKind<E>) -> Self {
        PlotError::Drawing(e.to_string())
    }
}

type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;

const FONT: &str = "sans-serif";
const TITLE_PX: u32 = 22;
const LABEL_PX: u32 = 15;
const TICK_PX: u32 = 13;
const LEGEND_PX: u32 = 14;

/// Okabe–Ito colour-blind-safe palette (black dropped), in the order series are coloured.
const PALETTE: [RGBColor; 7] = [
    RGBColor(0, 114, 178),   // blue
    RGBColor(213, 94, 0),    // vermillion
    RGBColor(0, 158, 115),   // bluish green
    RGBColor(204, 121, 167), // reddish purple
    RGBColor(230, 159, 0),   // orange
    RGBColor(86, 180, 233),  // sky blue
    RGBColor(240, 228, 66),  // yellow
];

fn palette(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

fn font(px: u32) -> TextStyle<'static> {
    TextStyle::from((FONT, px).into_font()).color(&BLACK)
}

/// Rough rendered width of `text` in pixels for a sans-serif font of `px` pixels. SVG text
/// has no metrics at layout time, so this deliberately over-estimates a little.
fn text_width(text: &str, px: u32) -> i32 {
    (text.chars().count() as f64 * px as f64 * 0.6).ceil() as i32
}

/// Render a figure of `size` pixels into memory with `draw`, then write it to `path`.
fn render_svg(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(&Area<'_>) -> Result<(), PlotError>,
) -> Result<(), PlotError> {
    let mut buf = String::new();
    {
        let root = SVGBackend::with_string(&mut buf, size).into_drawing_area();
        root.fill(&WHITE)?;
        draw(&root)?;
        root.present()?;
    }
    std::fs::write(path, buf)?;
    Ok(())
}

/// Draw `title` centred at the top of `area`; returns the area below it.
fn draw_title<'a>(area: &Area<'a>, title: &str) -> Result<Area<'a>, PlotError> {
    let (w, _) = area.dim_in_pixel();
    let band = TITLE_PX as i32 + 20;
    area.draw(&Text::new(
        title.to_string(),
        (w as i32 / 2, band / 2 + 2),
        font(TITLE_PX).pos(Pos::new(HPos::Center, VPos::Center)),
    ))?;
    Ok(area.split_vertically(band).1)
}

/// How a legend entry's key is drawn.
#[derive(Clone, Copy)]
enum Swatch {
    /// A filled box (box plots).
    Block,
    /// A short line with the marker of the given index (line plots).
    Line(usize),
}

struct LegendEntry {
    label: String,
    color: RGBColor,
    swatch: Swatch,
}

const LEGEND_ROW_PX: i32 = 24;
const LEGEND_KEY_PX: i32 = 30;
const LEGEND_GAP_PX: i32 = 28;

fn legend_entry_width(e: &LegendEntry) -> i32 {
    LEGEND_KEY_PX + 6 + text_width(&e.label, LEGEND_PX)
}

/// Pack legend entries into rows no wider than `width`; returns index ranges per row.
fn legend_rows(entries: &[LegendEntry], width: i32) -> Vec<std::ops::Range<usize>> {
    let mut rows = Vec::new();
    let mut start = 0;
    let mut used = 0;
    for (i, e) in entries.iter().enumerate() {
        let w = legend_entry_width(e);
        if i > start && used + LEGEND_GAP_PX + w > width {
            rows.push(start..i);
            start = i;
            used = 0;
        }
        used += if i > start { LEGEND_GAP_PX + w } else { w };
    }
    if start < entries.len() {
        rows.push(start..entries.len());
    }
    rows
}

/// Draw a horizontal, centred legend at the top of `area`; returns the area below it.
fn draw_legend<'a>(area: &Area<'a>, entries: &[LegendEntry]) -> Result<Area<'a>, PlotError> {
    let (w, _) = area.dim_in_pixel();
    let avail = w as i32 - 40;
    let rows = legend_rows(entries, avail);
    for (r, range) in rows.iter().enumerate() {
        let row = &entries[range.clone()];
        let total: i32 = row.iter().map(legend_entry_width).sum::<i32>()
            + LEGEND_GAP_PX * (row.len() as i32 - 1);
        let mut x = (w as i32 - total) / 2;
        let y = r as i32 * LEGEND_ROW_PX + LEGEND_ROW_PX / 2;
        for e in row {
            match e.swatch {
                Swatch::Block => {
                    area.draw(&Rectangle::new(
                        [(x + 6, y - 7), (x + LEGEND_KEY_PX - 6, y + 7)],
                        e.color.mix(0.45).filled(),
                    ))?;
                    area.draw(&Rectangle::new(
                        [(x + 6, y - 7), (x + LEGEND_KEY_PX - 6, y + 7)],
                        e.color.stroke_width(2),
                    ))?;
                }
                Swatch::Line(m) => {
                    area.draw(&PathElement::new(
                        vec![(x, y), (x + LEGEND_KEY_PX, y)],
                        e.color.stroke_width(2),
                    ))?;
                    draw_marker(area, (x + LEGEND_KEY_PX / 2, y), m, e.color)?;
                }
            }
            area.draw(&Text::new(
                e.label.clone(),
                (x + LEGEND_KEY_PX + 6, y),
                font(LEGEND_PX).pos(Pos::new(HPos::Left, VPos::Center)),
            ))?;
            x += legend_entry_width(e) + LEGEND_GAP_PX;
        }
    }
    let h = rows.len() as i32 * LEGEND_ROW_PX + 6;
    Ok(area.split_vertically(h).1)
}

/// Draw marker number `kind` (circle, square, triangle, diamond, cycling) centred at pixel
/// `at` of `area`.
fn draw_marker(
    area: &Area<'_>,
    at: (i32, i32),
    kind: usize,
    color: RGBColor,
) -> Result<(), PlotError> {
    let style = color.filled();
    let r = 4;
    match kind % 4 {
        0 => area.draw(&Circle::new(at, r, style))?,
        1 => area.draw(&Rectangle::new(
            [(at.0 - r, at.1 - r), (at.0 + r, at.1 + r)],
            style,
        ))?,
        2 => area.draw(&Polygon::new(
            vec![
                (at.0, at.1 - r - 1),
                (at.0 + r + 1, at.1 + r),
                (at.0 - r - 1, at.1 + r),
            ],
            style,
        ))?,
        _ => area.draw(&Polygon::new(
            vec![
                (at.0, at.1 - r - 1),
                (at.0 + r + 1, at.1),
                (at.0, at.1 + r + 1),
                (at.0 - r - 1, at.1),
            ],
            style,
        ))?,
    }
    Ok(())
}

/// Tick label for `v` on an axis spanning `span`: enough decimals to tell ticks apart.
fn fmt_tick(v: f64, span: f64) -> String {
    let decimals = if span > 0.0 && span.is_finite() {
        (2.0 - span.log10().floor()).clamp(0.0, 6.0) as usize
    } else {
        2
    };
    fmt_fixed(v, decimals)
}

/// Decimals needed to print the tick labels plotters chooses for `lo..hi` with at most `n`
/// labels exactly (0.25 needs 2, 0.5 needs 1), so all labels of an axis share one format.
fn axis_decimals(lo: f64, hi: f64, n: usize) -> usize {
    let ticks = RangedCoordf64::from(lo..hi).key_points(n);
    (0..6)
        .find(|&d| {
            let scale = 10f64.powi(d as i32);
            ticks.iter().all(|t| {
                let v = t * scale;
                (v - v.round()).abs() <= 1e-6 * v.abs().max(1.0)
            })
        })
        .unwrap_or(6)
}

/// `v` with `decimals` decimals, never as "-0".
fn fmt_fixed(v: f64, decimals: usize) -> String {
    let s = format!("{v:.decimals$}");
    if s.starts_with('-') && s[1..].chars().all(|c| c == '0' || c == '.') {
        s[1..].to_string()
    } else {
        s
    }
}

// ---------------------------------------------------------------------------------------
// Fig. 2: weight heat map
// ---------------------------------------------------------------------------------------

/// Viridis colour map anchors at 0, 0.1, ..., 1 (matplotlib's values).
const VIRIDIS: [(u8, u8, u8); 11] = [
    (0x44, 0x01, 0x54),
    (0x48, 0x24, 0x75),
    (0x41, 0x44, 0x87),
    (0x35, 0x5f, 0x8d),
    (0x2a, 0x78, 0x8e),
    (0x21, 0x91, 0x8c),
    (0x22, 0xa8, 0x84),
    (0x44, 0xbf, 0x70),
    (0x7a, 0xd1, 0x51),
    (0xbd, 0xdf, 0x26),
    (0xfd, 0xe7, 0x25),
];

/// Viridis colour for `t` in [0, 1] (clamped), linearly interpolated between anchors.
fn viridis(t: f64) -> RGBColor {
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let pos = t * (VIRIDIS.len() - 1) as f64;
    let i = (pos.floor() as usize).min(VIRIDIS.len() - 2);
    let f = pos - i as f64;
    let lerp = |a: u8, b: u8| (a as f64 + f * (b as f64 - a as f64)).round() as u8;
    let (a, b) = (VIRIDIS[i], VIRIDIS[i + 1]);
    RGBColor(lerp(a.0, b.0), lerp(a.1, b.1), lerp(a.2, b.2))
}

/// Number of cells per axis of the heat map.
const HEAT_CELLS: usize = 100;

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

/// One cluster of side-by-side box plots (in the study: one task).
#[derive(Debug, Clone, PartialEq)]
pub struct BoxGroup {
    /// Label under the cluster on the x axis (e.g. the task name).
    pub label: String,
    /// `(series name, samples)` per box, left to right. Boxes with the same series name get
    /// the same colour in every group and share one legend entry.
    pub series: Vec<(String, Vec<f64>)>,
}

/// A significance bracket between two boxes of the same group.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Significance {
    /// Index of the group in the `groups` slice.
    pub group: usize,
    /// Index of the first box within the group's `series`.
    pub a: usize,
    /// Index of the second box within the group's `series` (must differ from `a`).
    pub b: usize,
    /// p-value of the test between the two, in [0, 1].
    pub pvalue: f64,
}

/// Star label of a p-value: `***` p < 0.001, `**` p < 0.01, `*` p < 0.05, else `n.s.`.
pub fn stars(pvalue: f64) -> &'static str {
    if pvalue < 0.001 {
        "***"
    } else if pvalue < 0.01 {
        "**"
    } else if pvalue < 0.05 {
        "*"
    } else {
        "n.s."
    }
}

/// Summary of one sample for a Tukey box plot.
#[derive(Debug, Clone, PartialEq)]
pub struct BoxStats {
    /// First quartile (25th percentile).
    pub q1: f64,
    /// Median (50th percentile).
    pub median: f64,
    /// Third quartile (75th percentile).
    pub q3: f64,
    /// Lower whisker end: the smallest sample ≥ `q1 - 1.5·IQR`.
    pub whisker_lo: f64,
    /// Upper whisker end: the largest sample ≤ `q3 + 1.5·IQR`.
    pub whisker_hi: f64,
    /// Samples beyond the whiskers, ascending.
    pub outliers: Vec<f64>,
}

/// The `p`-quantile (`p` in [0, 1]) of ascending-sorted, non-empty `sorted`, by linear
/// interpolation between order statistics: with `h = (n − 1)·p`, the value is
/// `x[⌊h⌋] + (h − ⌊h⌋)·(x[⌊h⌋+1] − x[⌊h⌋])`. This is Hyndman & Fan's type 7, the default of
/// numpy's `percentile`/`quantile` and of R's `quantile`.
fn quantile_sorted(sorted: &[f64], p: f64) -> f64 {
    let h = (sorted.len() - 1) as f64 * p;
    let lo = h.floor() as usize;
    let hi = (lo + 1).min(sorted.len() - 1);
    sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
}

/// Tukey box-plot statistics of `values` (any order).
///
/// Quartiles use linear interpolation between order statistics — numpy's default, Hyndman &
/// Fan type 7: for sorted `x` of length n, `Q(p) = x[⌊h⌋] + (h − ⌊h⌋)(x[⌊h⌋+1] − x[⌊h⌋])`
/// with `h = (n − 1)p`. Whiskers extend to the most extreme samples within 1.5 IQR of the
/// box; anything beyond is an outlier. Fails on an empty or non-finite sample.
pub fn box_stats(values: &[f64]) -> Result<BoxStats, PlotError> {
    if values.is_empty() {
        return Err(PlotError::Empty("box plot sample has no values".into()));
    }
    if let Some(v) = values.iter().find(|v| !v.is_finite()) {
        return Err(PlotError::NonFinite(format!(
            "box plot sample contains {v}"
        )));
    }
    let mut s = values.to_vec();
    s.sort_by(f64::total_cmp);
    let q1 = quantile_sorted(&s, 0.25);
    let median = quantile_sorted(&s, 0.5);
    let q3 = quantile_sorted(&s, 0.75);
    let iqr = q3 - q1;
    let (fence_lo, fence_hi) = (q1 - 1.5 * iqr, q3 + 1.5 * iqr);
    let whisker_lo = s.iter().copied().find(|&v| v >= fence_lo).unwrap_or(q1);
    let whisker_hi = s
        .iter()
        .rev()
        .copied()
        .find(|&v| v <= fence_hi)
        .unwrap_or(q3);
    let outliers = s
        .iter()
        .copied()
        .filter(|&v| v < fence_lo || v > fence_hi)
        .collect();
    Ok(BoxStats {
        q1,
        median,
        q3,
        whisker_lo,
        whisker_hi,
        outliers,
    })
}

/// Most y tick labels on a box plot.
const BOX_Y_LABELS: usize = 8;

/// Box-plot x axis: `[-0.5, n - 0.5]` with ticks (and labels) only at the group centres
/// `0, 1, ..., n - 1`.
struct GroupAxis(usize);

impl Ranged for GroupAxis {
    type FormatOption = DefaultFormatting;
    type ValueType = f64;

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        let f = (value + 0.5) / self.0 as f64;
        limit.0 + (f * (limit.1 - limit.0) as f64).round() as i32
    }

    fn key_points<Hint: KeyPointHint>(&self, hint: Hint) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            Vec::new()
        } else {
            (0..self.0).map(|g| g as f64).collect()
        }
    }

    fn range(&self) -> std::ops::Range<f64> {
        -0.5..self.0 as f64 - 0.5
    }
}

/// Fig. 3: clusters of side-by-side box plots, one cluster per group, with significance
/// brackets.
///
/// Within each group the series are drawn left to right as Tukey box plots (see
/// [`box_stats`]: box from Q1 to Q3, a median line, whiskers to the furthest samples within
/// 1.5 IQR, outliers as dots). Colours are assigned per series *name* in order of first
/// appearance, and a legend above the plot lists each name once. Each [`Significance`]
/// draws a bracket above boxes `a` and `b` of group `group`, labelled with [`stars`] of its
/// p-value; brackets are stacked so they clear the boxes and each other.
///
/// Errors: no groups, a group without series or a series without samples
/// ([`PlotError::Empty`]); non-finite samples or p-values ([`PlotError::NonFinite`]); a
/// mark with an out-of-range or repeated index, or a p-value outside [0, 1]
/// ([`PlotError::Invalid`]).
pub fn box_plots(
    path: &Path,
    title: &str,
    y_label: &str,
    groups: &[BoxGroup],
    marks: &[Significance],
) -> Result<(), PlotError> {
    if groups.is_empty() {
        return Err(PlotError::Empty("box plot has no groups".into()));
    }
    // Statistics per group and series, colour index per series name.
    let mut names: Vec<&str> = Vec::new();
    let mut stats: Vec<Vec<(usize, BoxStats)>> = Vec::with_capacity(groups.len());
    for g in groups {
        if g.series.is_empty() {
            return Err(PlotError::Empty(format!(
                "group {:?} has no series",
                g.label
            )));
        }
        let mut row = Vec::with_capacity(g.series.len());
        for (name, values) in &g.series {
            let st = box_stats(values).map_err(|e| match e {
                PlotError::Empty(_) => PlotError::Empty(format!(
                    "series {name:?} of group {:?} has no values",
                    g.label
                )),
                PlotError::NonFinite(m) => {
                    PlotError::NonFinite(format!("series {name:?} of group {:?}: {m}", g.label))
                }
                other => other,
            })?;
            let colour = match names.iter().position(|n| n == name) {
                Some(c) => c,
                None => {
                    names.push(name);
                    names.len() - 1
                }
            };
            row.push((colour, st));
        }
        stats.push(row);
    }
    for m in marks {
        if !m.pvalue.is_finite() {
            return Err(PlotError::NonFinite(format!(
                "p-value {} of significance mark {m:?}",
                m.pvalue
            )));
        }
        if !(0.0..=1.0).contains(&m.pvalue) {
            return Err(PlotError::Invalid(format!(
                "p-value {} outside [0, 1] in significance mark {m:?}",
                m.pvalue
            )));
        }
        let Some(g) = groups.get(m.group) else {
            return Err(PlotError::Invalid(format!(
                "significance mark names group {} but there are {} groups",
                m.group,
                groups.len()
            )));
        };
        let k = g.series.len();
        if m.a >= k || m.b >= k || m.a == m.b {
            return Err(PlotError::Invalid(format!(
                "significance mark compares boxes {} and {} of group {:?}, which has {k} \
                 boxes (indices must differ and be < {k})",
                m.a, m.b, g.label
            )));
        }
    }

    // Data extent (whiskers and outliers included).
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for st in stats.iter().flatten().map(|(_, s)| s) {
        let smin = st
            .outliers
            .first()
            .map_or(st.whisker_lo, |&o| o.min(st.whisker_lo));
        let smax = st
            .outliers
            .last()
            .map_or(st.whisker_hi, |&o| o.max(st.whisker_hi));
        lo = lo.min(smin);
        hi = hi.max(smax);
    }
    let data_span = if hi > lo {
        hi - lo
    } else {
        lo.abs().max(1.0) * 0.1
    };
    let step = 0.09 * data_span; // vertical distance between stacked brackets

    // Box geometry: group g is centred on x = g; its boxes share 80% of the unit slot.
    let slot = |g: usize| 0.8 / groups[g].series.len() as f64;
    let centre = |g: usize, i: usize| g as f64 - 0.4 + (i as f64 + 0.5) * slot(g);

    // Bracket placement: narrow brackets first, each above the boxes it spans and above any
    // already placed bracket it overlaps.
    let mut order: Vec<usize> = (0..marks.len()).collect();
    order.sort_by_key(|&k| (marks[k].group, marks[k].a.abs_diff(marks[k].b)));
    let mut placed: Vec<(usize, usize, usize, f64)> = Vec::new(); // (group, left, right, y)
    let mut bracket_y = vec![0.0; marks.len()];
    for &k in &order {
        let m = marks[k];
        let (l, r) = (m.a.min(m.b), m.a.max(m.b));
        let top_boxes = stats[m.group][l..=r]
            .iter()
            .map(|(_, s)| {
                s.outliers
                    .last()
                    .map_or(s.whisker_hi, |&o| o.max(s.whisker_hi))
            })
            .fold(f64::NEG_INFINITY, f64::max);
        let top_brackets = placed
            .iter()
            .filter(|&&(g, pl, pr, _)| g == m.group && pl <= r && l <= pr)
            .map(|&(_, _, _, y)| y)
            .fold(f64::NEG_INFINITY, f64::max);
        let y = top_boxes.max(top_brackets) + step;
        bracket_y[k] = y;
        placed.push((m.group, l, r, y));
    }
    let top = bracket_y
        .iter()
        .copied()
        .fold(hi, f64::max)
        .max(hi + 0.4 * step)
        + if marks.is_empty() { 0.0 } else { 0.9 * step };
    let y_range = (lo - 0.06 * data_span)..(top + 0.02 * data_span);

    let total_boxes: usize = groups.iter().map(|g| g.series.len()).sum();
    let width = (180 + total_boxes * 52 + groups.len() * 30).clamp(720, 1800) as u32;
    let legend: Vec<LegendEntry> = names
        .iter()
        .enumerate()
        .map(|(c, n)| LegendEntry {
            label: n.to_string(),
            color: palette(c),
            swatch: Swatch::Block,
        })
        .collect();

    render_svg(path, (width, 580), |root| {
        let body = draw_title(root, title)?;
        let body = draw_legend(&body, &legend)?;
        let mut chart = ChartBuilder::on(&body)
            .margin_left(10)
            .margin_right(20)
            .margin_top(8)
            .margin_bottom(8)
            .x_label_area_size(40)
            .y_label_area_size(76)
            .build_cartesian_2d(GroupAxis(groups.len()), y_range.clone())?;
        let y_dec = axis_decimals(y_range.start, y_range.end, BOX_Y_LABELS);
        chart
            .configure_mesh()
            .disable_x_mesh()
            .bold_line_style(BLACK.mix(0.12))
            .light_line_style(TRANSPARENT)
            .y_desc(y_label)
            .axis_desc_style(font(LABEL_PX))
            .label_style(font(TICK_PX))
            .x_label_style(font(LABEL_PX))
            .x_label_formatter(&|x| {
                let g = x.round();
                if g >= 0.0 && (g as usize) < groups.len() {
                    groups[g as usize].label.clone()
                } else {
                    String::new()
                }
            })
            .y_labels(BOX_Y_LABELS)
            .y_label_formatter(&|v| fmt_fixed(*v, y_dec))
            .draw()?;

        for (g, row) in stats.iter().enumerate() {
            let half = 0.35 * slot(g);
            for (i, (c, st)) in row.iter().enumerate() {
                let x = centre(g, i);
                let colour = palette(*c);
                let line = colour.stroke_width(2);
                chart.draw_series([
                    PathElement::new(vec![(x, st.q3), (x, st.whisker_hi)], line),
                    PathElement::new(vec![(x, st.q1), (x, st.whisker_lo)], line),
                    PathElement::new(
                        vec![
                            (x - half / 2.0, st.whisker_hi),
                            (x + half / 2.0, st.whisker_hi),
                        ],
                        line,
                    ),
                    PathElement::new(
                        vec![
                            (x - half / 2.0, st.whisker_lo),
                            (x + half / 2.0, st.whisker_lo),
                        ],
                        line,
                    ),
                ])?;
                chart.draw_series(std::iter::once(Rectangle::new(
                    [(x - half, st.q1), (x + half, st.q3)],
                    colour.mix(0.45).filled(),
                )))?;
                chart.draw_series(std::iter::once(Rectangle::new(
                    [(x - half, st.q1), (x + half, st.q3)],
                    line,
                )))?;
                chart.draw_series(std::iter::once(PathElement::new(
                    vec![(x - half, st.median), (x + half, st.median)],
                    BLACK.stroke_width(3),
                )))?;
                chart.draw_series(
                    st.outliers
                        .iter()
                        .map(|&o| Circle::new((x, o), 3, colour.filled())),
                )?;
            }
        }

        let tick = 0.25 * step;
        for (m, &y) in marks.iter().zip(&bracket_y) {
            let (xa, xb) = (centre(m.group, m.a), centre(m.group, m.b));
            let (xl, xr) = (xa.min(xb), xa.max(xb));
            chart.draw_series(std::iter::once(PathElement::new(
                vec![(xl, y - tick), (xl, y), (xr, y), (xr, y - tick)],
                BLACK.stroke_width(1),
            )))?;
            chart.draw_series(std::iter::once(Text::new(
                stars(m.pvalue).to_string(),
                ((xl + xr) / 2.0, y + 0.08 * step),
                font(TICK_PX).pos(Pos::new(HPos::Center, VPos::Bottom)),
            )))?;
        }
        Ok(())
    })
}

// ---------------------------------------------------------------------------------------
// Line plots
// ---------------------------------------------------------------------------------------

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
fn clipped_runs(pts: &[(f64, f64)], ylo: f64, yhi: f64) -> Vec<Vec<(f64, f64)>> {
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

#[cfg(test)]
mod tests {
    use super::*;

    fn out_dir() -> tempfile::TempDir {
        tempfile::Builder::new()
            .prefix("muster-plot-")
            .tempdir()
            .expect("temp dir")
    }

    /// Read `path` and check it looks like a finished SVG document.
    fn read_svg(path: &Path) -> String {
        let s = std::fs::read_to_string(path).expect("svg written");
        assert!(s.len() > 500, "suspiciously small SVG: {} bytes", s.len());
        assert!(s.contains("<svg"), "no <svg> element");
        assert!(s.trim_end().ends_with("</svg>"), "SVG not closed");
        s
    }

    fn paper_weight(o: f64, d: f64) -> f64 {
        d / 2.0 * (2.0 * o + 0.5).cos() + 0.5
    }

    /// Save renders for visual inspection when MUSTER_PLOT_SAMPLES names a directory.
    fn keep(path: &Path) {
        if let Ok(dir) = std::env::var("MUSTER_PLOT_SAMPLES") {
            let dest = Path::new(&dir).join(path.file_name().unwrap());
            std::fs::copy(path, dest).unwrap();
        }
    }

    #[test]
    fn quantiles_match_numpy_linear() {
        // numpy.percentile([1, 2, 3, 4], [25, 50, 75]) == [1.75, 2.5, 3.25]
        let s = box_stats(&[4.0, 1.0, 3.0, 2.0]).unwrap();
        assert_eq!((s.q1, s.median, s.q3), (1.75, 2.5, 3.25));
        // numpy.percentile([1, 2, 3, 4, 5], [25, 50, 75]) == [2, 3, 4]
        let s = box_stats(&[5.0, 3.0, 1.0, 4.0, 2.0]).unwrap();
        assert_eq!((s.q1, s.median, s.q3), (2.0, 3.0, 4.0));
        // numpy.percentile([7, 15, 36, 39, 40, 41], [25, 50, 75]) == [20.25, 37.5, 39.75]
        let s = box_stats(&[7.0, 15.0, 36.0, 39.0, 40.0, 41.0]).unwrap();
        assert!((s.q1 - 20.25).abs() < 1e-12);
        assert!((s.median - 37.5).abs() < 1e-12);
        assert!((s.q3 - 39.75).abs() < 1e-12);
        // IQR 19.5, fences -9 and 69: no outliers, whiskers at the extremes.
        assert_eq!((s.whisker_lo, s.whisker_hi), (7.0, 41.0));
        assert!(s.outliers.is_empty());
        // A single value is its own quartiles.
        let s = box_stats(&[0.3]).unwrap();
        assert_eq!((s.q1, s.median, s.q3), (0.3, 0.3, 0.3));
        assert_eq!((s.whisker_lo, s.whisker_hi), (0.3, 0.3));
    }

    #[test]
    fn whiskers_and_outliers() {
        // Sorted: -5 1 2 2 3 3 4 4 5 6 20 (n = 11). numpy: q1 = x[2.5] = 2, median = x[5] = 3,
        // q3 = x[7.5] = 4.5; IQR 2.5, fences -1.75 and 8.25.
        let s = box_stats(&[1.0, 2.0, 3.0, 4.0, 5.0, -5.0, 20.0, 6.0, 2.0, 3.0, 4.0]).unwrap();
        assert_eq!((s.q1, s.median, s.q3), (2.0, 3.0, 4.5));
        assert_eq!(s.outliers, vec![-5.0, 20.0]);
        assert_eq!((s.whisker_lo, s.whisker_hi), (1.0, 6.0));
    }

    #[test]
    fn box_stats_errors() {
        assert!(matches!(box_stats(&[]), Err(PlotError::Empty(_))));
        assert!(matches!(
            box_stats(&[1.0, f64::NAN]),
            Err(PlotError::NonFinite(_))
        ));
    }

    #[test]
    fn star_thresholds() {
        assert_eq!(stars(0.0005), "***");
        assert_eq!(stars(0.001), "**");
        assert_eq!(stars(0.009), "**");
        assert_eq!(stars(0.01), "*");
        assert_eq!(stars(0.049), "*");
        assert_eq!(stars(0.05), "n.s.");
        assert_eq!(stars(1.0), "n.s.");
    }

    #[test]
    fn tick_formatting() {
        assert_eq!(fmt_tick(0.25, 1.0), "0.25");
        assert_eq!(fmt_tick(-0.0001, 1.0), "0.00");
        assert_eq!(fmt_tick(12.345, 50.0), "12.3");
        assert_eq!(fmt_fixed(-0.0, 1), "0.0");
        assert_eq!(fmt_fixed(-0.25, 2), "-0.25");
        assert_eq!(axis_decimals(0.0, 100.0, 10), 0);
        assert_eq!(axis_decimals(0.0, 1.0, 8), 1);
        assert_eq!(axis_decimals(0.0, 0.55, 8), 1);
        assert_eq!(axis_decimals(0.0, 0.2, 10), 2);
    }

    #[test]
    fn colormap_ends() {
        assert_eq!(viridis(0.0), RGBColor(0x44, 0x01, 0x54));
        assert_eq!(viridis(1.0), RGBColor(0xfd, 0xe7, 0x25));
        assert_eq!(viridis(2.0), viridis(1.0));
        assert_eq!(viridis(f64::NAN), viridis(0.0));
    }

    #[test]
    fn heatmap_renders() {
        let dir = out_dir();
        let path = dir.path().join("weight_heatmap.svg");
        weight_heatmap(&path, paper_weight, "Weight function W(CV_obs, CV_div)").unwrap();
        let s = read_svg(&path);
        assert!(s.contains("Weight function W(CV_obs, CV_div)"));
        assert!(s.contains("CV_obs (observed variation)"));
        assert!(s.contains("CV_div (inherent diversity)"));
        assert!(s.contains("(min)") && s.contains("(max)"));
        assert!(s.matches("<rect").count() >= HEAT_CELLS * HEAT_CELLS);
        keep(&path);
    }

    #[test]
    fn heatmap_constant_weight_renders() {
        let dir = out_dir();
        let path = dir.path().join("flat.svg");
        weight_heatmap(&path, |_, _| 1.0, "flat").unwrap();
        read_svg(&path);
    }

    #[test]
    fn heatmap_rejects_non_finite() {
        let dir = out_dir();
        let path = dir.path().join("nan.svg");
        let err = weight_heatmap(&path, |o, _| if o > 0.5 { f64::NAN } else { 0.0 }, "t");
        assert!(matches!(err, Err(PlotError::NonFinite(_))), "{err:?}");
        assert!(!path.exists(), "nothing written on error");
    }

    fn sample(seed: u64, n: usize, mean: f64, sd: f64) -> Vec<f64> {
        // Small deterministic LCG + Box–Muller; no rand dependency needed in tests.
        let mut state = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let mut uniform = move || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        (0..n)
            .map(|_| {
                let (u1, u2) = (uniform(), uniform());
                mean + sd * (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
            })
            .collect()
    }

    fn fig3_groups() -> Vec<BoxGroup> {
        let methods = ["preference", "no_preference", "no_inherent_diversity"];
        (0..4)
            .map(|t| BoxGroup {
                label: format!("task {}", t + 1),
                series: methods
                    .iter()
                    .enumerate()
                    .map(|(m, name)| {
                        let mean = [0.12, 0.25, 0.2][m] + 0.03 * t as f64;
                        let seed = (t * 3 + m) as u64;
                        (name.to_string(), sample(seed, 40, mean, 0.05))
                    })
                    .collect(),
            })
            .collect()
    }

    fn fig3_marks() -> Vec<Significance> {
        let mut marks = Vec::new();
        for g in 0..4 {
            marks.push(Significance {
                group: g,
                a: 0,
                b: 1,
                pvalue: [0.0001, 0.004, 0.03, 0.2][g],
            });
            marks.push(Significance {
                group: g,
                a: 0,
                b: 2,
                pvalue: [0.0002, 0.02, 0.3, 0.0009][g],
            });
            marks.push(Significance {
                group: g,
                a: 1,
                b: 2,
                pvalue: 0.5,
            });
        }
        marks
    }

    #[test]
    fn box_plots_render() {
        let dir = out_dir();
        let path = dir.path().join("box_plots.svg");
        box_plots(
            &path,
            "Trait mismatch per task",
            "normalised error",
            &fig3_groups(),
            &fig3_marks(),
        )
        .unwrap();
        let s = read_svg(&path);
        for needle in [
            "Trait mismatch per task",
            "normalised error",
            "preference",
            "no_preference",
            "no_inherent_diversity",
            "task 1",
            "task 4",
            "***",
            "n.s.",
        ] {
            assert!(s.contains(needle), "SVG lacks {needle:?}");
        }
        keep(&path);
    }

    #[test]
    fn box_plots_without_marks_and_with_outliers() {
        let dir = out_dir();
        let path = dir.path().join("box_plain.svg");
        let groups = vec![BoxGroup {
            label: "only".into(),
            series: vec![
                ("a".into(), vec![1.0, 2.0, 3.0, 4.0, 30.0]),
                ("b".into(), vec![2.0; 5]),
            ],
        }];
        box_plots(&path, "plain", "y", &groups, &[]).unwrap();
        let s = read_svg(&path);
        assert!(s.contains("plain") && s.contains("<circle"));
        // All samples equal: a degenerate but drawable y range.
        let flat = vec![BoxGroup {
            label: "flat".into(),
            series: vec![("a".into(), vec![0.0; 3]), ("b".into(), vec![0.0; 3])],
        }];
        let mark = Significance {
            group: 0,
            a: 1,
            b: 0,
            pvalue: 1.0,
        };
        box_plots(&path, "flat", "y", &flat, &[mark]).unwrap();
        read_svg(&path);
    }

    #[test]
    fn box_plots_errors() {
        let dir = out_dir();
        let path = dir.path().join("bad.svg");
        let groups = fig3_groups();
        let run = |groups: &[BoxGroup], marks: &[Significance]| {
            box_plots(&path, "t", "y", groups, marks).unwrap_err()
        };
        assert!(matches!(run(&[], &[]), PlotError::Empty(_)));
        let no_series = [BoxGroup {
            label: "x".into(),
            series: vec![],
        }];
        assert!(matches!(run(&no_series, &[]), PlotError::Empty(_)));
        let empty_series = [BoxGroup {
            label: "x".into(),
            series: vec![("a".into(), vec![])],
        }];
        assert!(matches!(run(&empty_series, &[]), PlotError::Empty(_)));
        let nan = [BoxGroup {
            label: "x".into(),
            series: vec![("a".into(), vec![1.0, f64::INFINITY])],
        }];
        assert!(matches!(run(&nan, &[]), PlotError::NonFinite(_)));
        let mark = |group, a, b, pvalue| Significance {
            group,
            a,
            b,
            pvalue,
        };
        assert!(matches!(
            run(&groups, &[mark(9, 0, 1, 0.1)]),
            PlotError::Invalid(_)
        ));
        assert!(matches!(
            run(&groups, &[mark(0, 0, 3, 0.1)]),
            PlotError::Invalid(_)
        ));
        assert!(matches!(
            run(&groups, &[mark(0, 1, 1, 0.1)]),
            PlotError::Invalid(_)
        ));
        assert!(matches!(
            run(&groups, &[mark(0, 0, 1, 1.5)]),
            PlotError::Invalid(_)
        ));
        assert!(matches!(
            run(&groups, &[mark(0, 0, 1, f64::NAN)]),
            PlotError::NonFinite(_)
        ));
        assert!(!path.exists());
    }

    fn accuracy_series() -> Vec<(String, Vec<(f64, f64)>)> {
        ["scenario A", "scenario B", "scenario C", "scenario D"]
            .iter()
            .enumerate()
            .map(|(s, name)| {
                let pts = [1, 2, 5, 10, 20, 50, 100]
                    .iter()
                    .map(|&n| {
                        let n = n as f64;
                        (n, 1.0 - (0.5 + 0.1 * s as f64) * (-n / 15.0).exp())
                    })
                    .collect();
                (name.to_string(), pts)
            })
            .collect()
    }

    #[test]
    fn line_plot_renders() {
        let dir = out_dir();
        let path = dir.path().join("line_accuracy.svg");
        line_plot(
            &path,
            "Ordering accuracy vs. number of demonstrations",
            "N (demonstrations)",
            "ordering accuracy",
            &accuracy_series(),
            Some((0.0, 1.05)),
        )
        .unwrap();
        let s = read_svg(&path);
        for needle in [
            "Ordering accuracy vs. number of demonstrations",
            "N (demonstrations)",
            "ordering accuracy",
            "scenario A",
            "scenario D",
        ] {
            assert!(s.contains(needle), "SVG lacks {needle:?}");
        }
        keep(&path);
    }

    #[test]
    fn line_plot_auto_range_and_single_point() {
        let dir = out_dir();
        let path = dir.path().join("line_topk.svg");
        let series = vec![
            (
                "solve time (s)".to_string(),
                vec![(1.0, 0.02), (3.0, 0.3), (5.0, 1.9), (10.0, 12.5)],
            ),
            ("one point".to_string(), vec![(4.0, 6.0)]),
        ];
        line_plot(&path, "Solve time vs. top-k", "k", "seconds", &series, None).unwrap();
        let s = read_svg(&path);
        assert!(s.contains("solve time (s)") && s.contains("one point"));
        keep(&path);
        let path = dir.path().join("line_single.svg");
        line_plot(
            &path,
            "single",
            "x",
            "y",
            &[("s".into(), vec![(1.0, 1.0)])],
            None,
        )
        .unwrap();
        read_svg(&path);
    }

    #[test]
    fn clipping_cuts_segments_at_the_band() {
        let runs = clipped_runs(&[(0.0, 0.0), (1.0, 2.0), (2.0, 0.0), (3.0, 0.5)], 0.0, 1.0);
        assert_eq!(
            runs,
            vec![
                vec![(0.0, 0.0), (0.5, 1.0)],
                vec![(1.5, 1.0), (2.0, 0.0), (3.0, 0.5)]
            ]
        );
        assert!(clipped_runs(&[(0.0, 5.0), (1.0, 6.0)], 0.0, 1.0).is_empty());
        assert_eq!(
            clipped_runs(&[(0.0, 0.5)], 0.0, 1.0),
            vec![vec![(0.0, 0.5)]]
        );
        assert!(clipped_runs(&[(0.0, 2.0)], 0.0, 1.0).is_empty());
    }

    #[test]
    fn line_plot_errors() {
        let dir = out_dir();
        let path = dir.path().join("bad_line.svg");
        let run = |series: &[(String, Vec<(f64, f64)>)], yr| {
            line_plot(&path, "t", "x", "y", series, yr).unwrap_err()
        };
        assert!(matches!(run(&[], None), PlotError::Empty(_)));
        assert!(matches!(
            run(&[("a".into(), vec![])], None),
            PlotError::Empty(_)
        ));
        assert!(matches!(
            run(&[("a".into(), vec![(0.0, f64::NAN)])], None),
            PlotError::NonFinite(_)
        ));
        let ok = [("a".to_string(), vec![(0.0, 1.0), (1.0, 2.0)])];
        assert!(matches!(run(&ok, Some((1.0, 1.0))), PlotError::Invalid(_)));
        assert!(matches!(
            run(&ok, Some((0.0, f64::INFINITY))),
            PlotError::NonFinite(_)
        ));
        assert!(!path.exists());
    }

    #[test]
    fn io_error_is_reported() {
        let dir = out_dir();
        let path = dir.path().join("missing-dir").join("x.svg");
        let err = line_plot(
            &path,
            "t",
            "x",
            "y",
            &[("a".into(), vec![(0.0, 1.0)])],
            None,
        );
        assert!(matches!(err, Err(PlotError::Io(_))), "{err:?}");
    }
}
