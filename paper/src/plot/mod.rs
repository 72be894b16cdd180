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
#[non_exhaustive]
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

mod boxes;
mod heatmap;
mod line;

pub use boxes::{box_plots, box_stats, stars, BoxGroup, BoxStats, Significance};
pub use heatmap::weight_heatmap;
pub use line::line_plot;

#[cfg(test)]
mod tests;
