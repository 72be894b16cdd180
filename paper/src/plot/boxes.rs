//! Box plots with significance marks, and the box statistics behind them.

use super::*;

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
    let (names, stats) = group_stats(groups)?;
    check_marks(groups, marks)?;
    let layout = BoxLayout::new(&stats, marks);

    let total_boxes: usize = groups.iter().map(|g| g.series.len()).sum();
    let width = (180 + total_boxes * 52 + groups.len() * 30).clamp(720, 1800) as u32;
    let legend = box_legend(&names);

    render_svg(path, (width, 580), |root| {
        let body = draw_title(root, title)?;
        let body = draw_legend(&body, &legend)?;
        let mut chart = draw_box_axes(&body, y_label, groups, layout.y_range.clone())?;
        for (g, row) in stats.iter().enumerate() {
            let half = 0.35 * slot(groups, g);
            for (i, (c, st)) in row.iter().enumerate() {
                draw_box(&mut chart, centre(groups, g, i), half, palette(*c), st)?;
            }
        }
        for (m, &y) in marks.iter().zip(&layout.bracket_y) {
            draw_bracket(&mut chart, groups, m, y, layout.step)?;
        }
        Ok(())
    })
}

/// The chart of a box plot: group clusters along x, sample values along y.
type BoxChart<'a, 'b> = ChartContext<'a, SVGBackend<'b>, Cartesian2d<GroupAxis, RangedCoordf64>>;

/// Box statistics per group and series, each with the colour index of its series.
type GroupStats = Vec<Vec<(usize, BoxStats)>>;

/// Box statistics per group and series, each with its colour index, and the series names in
/// colour order: a name's colour is its position in order of first appearance.
fn group_stats(groups: &[BoxGroup]) -> Result<(Vec<&str>, GroupStats), PlotError> {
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
    Ok((names, stats))
}

/// Checks every significance mark: a finite p-value in [0, 1], an existing group and two
/// distinct boxes of it.
fn check_marks(groups: &[BoxGroup], marks: &[Significance]) -> Result<(), PlotError> {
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
    Ok(())
}

/// The vertical layout of a box plot: the y range, the distance between stacked brackets
/// and the height of each mark's bracket.
struct BoxLayout {
    y_range: std::ops::Range<f64>,
    /// Vertical distance between stacked brackets.
    step: f64,
    /// Height of each mark's bracket, in `marks` order.
    bracket_y: Vec<f64>,
}

impl BoxLayout {
    fn new(stats: &[Vec<(usize, BoxStats)>], marks: &[Significance]) -> BoxLayout {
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
        let bracket_y = place_brackets(stats, marks, step);
        let top = bracket_y
            .iter()
            .copied()
            .fold(hi, f64::max)
            .max(hi + 0.4 * step)
            + if marks.is_empty() { 0.0 } else { 0.9 * step };
        let y_range = (lo - 0.06 * data_span)..(top + 0.02 * data_span);
        BoxLayout {
            y_range,
            step,
            bracket_y,
        }
    }
}

/// Bracket placement: narrow brackets first, each `step` above the boxes it spans and above
/// any already placed bracket it overlaps. Returns each mark's bracket height.
fn place_brackets(stats: &[Vec<(usize, BoxStats)>], marks: &[Significance], step: f64) -> Vec<f64> {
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
    bracket_y
}

/// Width of one box's slot in group `g`: the group's boxes share 80% of the unit slot.
fn slot(groups: &[BoxGroup], g: usize) -> f64 {
    0.8 / groups[g].series.len() as f64
}

/// Centre of box `i` of group `g`; group `g` is centred on x = g.
fn centre(groups: &[BoxGroup], g: usize, i: usize) -> f64 {
    g as f64 - 0.4 + (i as f64 + 0.5) * slot(groups, g)
}

/// One legend entry per series name, in colour order.
fn box_legend(names: &[&str]) -> Vec<LegendEntry> {
    names
        .iter()
        .enumerate()
        .map(|(c, n)| LegendEntry {
            label: n.to_string(),
            color: palette(c),
            swatch: Swatch::Block,
        })
        .collect()
}

/// The chart and its axes: group labels under the clusters, `y_label` and fixed-decimal
/// ticks on the y axis, horizontal grid lines only.
fn draw_box_axes<'a, 'b>(
    body: &'a Area<'b>,
    y_label: &str,
    groups: &[BoxGroup],
    y_range: std::ops::Range<f64>,
) -> Result<BoxChart<'a, 'b>, PlotError> {
    let mut chart = ChartBuilder::on(body)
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
    Ok(chart)
}

/// One Tukey box centred at `x`, `2·half` wide: whiskers with caps, the box from Q1 to Q3
/// (filled, then outlined), the median line and the outliers.
fn draw_box(
    chart: &mut BoxChart<'_, '_>,
    x: f64,
    half: f64,
    colour: RGBColor,
    st: &BoxStats,
) -> Result<(), PlotError> {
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
    Ok(())
}

/// The bracket of mark `m` at height `y` over its two boxes, with ticks down at both ends
/// and the [`stars`] of its p-value above.
fn draw_bracket(
    chart: &mut BoxChart<'_, '_>,
    groups: &[BoxGroup],
    m: &Significance,
    y: f64,
    step: f64,
) -> Result<(), PlotError> {
    let tick = 0.25 * step;
    let (xa, xb) = (centre(groups, m.group, m.a), centre(groups, m.group, m.b));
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
    Ok(())
}
