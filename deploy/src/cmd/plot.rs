//! `unidex plot`: a run's learning curve as a PNG, from the metrics lines that `unidex train
//! --json` and `unidex metrics --json` print (one [`Metrics`] JSON object per line).
//!
//! The figure is four panels sharing one x axis, wall-clock minutes (env steps along the top):
//! success rate, episode return, the per-step reward terms, and policy entropy. Text comes from
//! the DejaVu Sans font bundled in `deploy/assets/fonts/`, so drawing needs no system font
//! library (fontconfig, freetype) at build or run time.

use std::ops::Range;
use std::path::Path;

use anyhow::{Context, anyhow};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use unidex_common::atomic_file::write_atomically;
use unidex_common::env::RewardTerms;
use unidex_common::msg::Metrics;

/// The PNG's size in pixels: wide enough for two hours of updates to stay legible, tall enough
/// for four panels of readable height.
pub const WIDTH: u32 = 1400;
/// See [`WIDTH`].
pub const HEIGHT: u32 = 1600;

/// Bundled rather than looked up, so a bare machine (CI) draws the same text as a desktop.
static FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
/// The family name plotters' text styles ask for; the bundled font is registered under it.
const FAMILY: &str = "sans-serif";

/// Matplotlib's tab10: distinct, and familiar to anyone reading learning curves.
const COLOURS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];
/// Success rate and return are means over the few episodes that ended in one update, so they
/// are noisy; a trailing mean over this many of them shows the trend.
const SMOOTH: usize = 10;
/// At most this many x ticks: the width holds that many env-step labels ("1.25M") apart.
const X_TICKS: usize = 12;

/// Draws the learning curve in `metrics` into the PNG `out`, titled `title` (default: the
/// metrics file's name). The PNG is written to a temporary file beside `out` and renamed, so a
/// failure leaves no partial file.
pub fn run(metrics: &Path, out: &Path, title: Option<&str>) -> anyhow::Result<()> {
    let records = read_metrics(metrics)?;
    let curves = Curves::new(&records);
    let title = match title {
        Some(t) => t.to_owned(),
        None => {
            metrics.file_name().map_or_else(|| metrics.display().to_string(), |n| n.to_string_lossy().into())
        }
    };
    let rgb = draw(&curves, &title, &summary(&records, &curves))?;
    write_png(out, &rgb).with_context(|| format!("writing {}", out.display()))?;
    tracing::info!("{}: {} updates plotted", out.display(), records.len());
    Ok(())
}

/// Reads every metrics line of `path`. A last line without its newline is a write still in
/// progress (a run writing the file now): skipped if it does not parse. Any other bad line is an
/// error naming the file and line, since a plot silently missing updates would mislead.
fn read_metrics(path: &Path) -> anyhow::Result<Vec<Metrics>> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    let lines: Vec<&[u8]> = bytes.split(|&b| b == b'\n').collect();
    // After a final newline `split` yields one empty piece, skipped below as blank.
    let unfinished = lines.len() - 1;
    let mut records = Vec::new();
    for (i, line) in lines.iter().enumerate() {
        let line = line.trim_ascii();
        if line.is_empty() {
            continue;
        }
        match Metrics::decode(line) {
            Ok(m) => records.push(m),
            Err(e) if i == unfinished => {
                tracing::warn!("{}: line {}: skipped an unfinished last line ({e})", path.display(), i + 1);
            }
            Err(e) => return Err(anyhow!(e).context(format!("{}: line {}", path.display(), i + 1))),
        }
    }
    anyhow::ensure!(!records.is_empty(), "{}: no metrics lines", path.display());
    Ok(records)
}

/// The plotted series, each point (wall-clock minutes, value).
struct Curves {
    /// Wall-clock minutes of each record, increasing.
    minutes: Vec<f64>,
    /// Env steps of each record.
    env_steps: Vec<f64>,
    /// Only the updates in which episodes ended.
    success: Vec<(f64, f64)>,
    /// Only the updates in which evaluation episodes (the mean action) ended.
    eval_success: Vec<(f64, f64)>,
    /// Only the updates in which episodes ended.
    episode_return: Vec<(f64, f64)>,
    /// By term name, in [`RewardTerms::NAMES`] order, then any others by name.
    terms: Vec<(String, Vec<(f64, f64)>)>,
    entropy: Vec<(f64, f64)>,
}

impl Curves {
    fn new(records: &[Metrics]) -> Self {
        // `wall_s` counts from its learner's start, so it falls back to ~0 when a run resumes
        // in a new learner; later records are shifted by the earlier learners' time so the axis
        // keeps increasing.
        let mut offset = 0.0;
        let mut previous = 0.0;
        let minutes: Vec<f64> = records
            .iter()
            .map(|m| {
                if m.wall_s < previous {
                    offset += previous;
                }
                previous = m.wall_s;
                (offset + m.wall_s) / 60.0
            })
            .collect();
        let at = |value: fn(&Metrics) -> Option<f64>| -> Vec<(f64, f64)> {
            minutes.iter().zip(records).filter_map(|(&t, m)| value(m).map(|v| (t, v))).collect()
        };
        let mut names: Vec<&String> = records.iter().flat_map(|m| m.reward_terms.keys()).collect();
        names.sort_by_key(|n| {
            (RewardTerms::NAMES.iter().position(|t| t == n).unwrap_or(RewardTerms::NAMES.len()), n.as_str())
        });
        names.dedup();
        let terms = names
            .into_iter()
            .map(|name| {
                let points = minutes
                    .iter()
                    .zip(records)
                    .filter_map(|(&t, m)| m.reward_terms.get(name).map(|&v| (t, v)))
                    .collect();
                (name.clone(), points)
            })
            .collect();
        Self {
            success: at(|m| m.success_rate),
            eval_success: at(|m| m.eval_success_rate),
            episode_return: at(|m| m.episode_return),
            entropy: at(|m| Some(m.entropy)),
            env_steps: records.iter().map(|m| m.env_steps as f64).collect(),
            terms,
            minutes,
        }
    }

    /// The x range: first to last record (a lone record gets a minute around it).
    fn x_range(&self) -> Range<f64> {
        let (first, last) = (self.minutes[0], self.minutes[self.minutes.len() - 1]);
        if last > first { first..last } else { first - 0.5..first + 0.5 }
    }

    /// Env steps at `minute`, interpolated between records, for the top axis's labels (env
    /// steps grow with time but not at a constant rate, so they cannot be a linear axis).
    fn env_steps_at(&self, minute: f64) -> f64 {
        let i = self.minutes.partition_point(|&t| t < minute);
        if i == 0 {
            return self.env_steps[0];
        }
        if i == self.minutes.len() {
            return self.env_steps[i - 1];
        }
        let (t0, t1) = (self.minutes[i - 1], self.minutes[i]);
        let f = if t1 > t0 { (minute - t0) / (t1 - t0) } else { 1.0 };
        self.env_steps[i - 1] + f * (self.env_steps[i] - self.env_steps[i - 1])
    }
}

/// The line under the title: what the run reached, so a reader need not read it off the axes.
fn summary(records: &[Metrics], curves: &Curves) -> String {
    let last = &records[records.len() - 1];
    let mut s = format!(
        "run {} — {} updates, {} env steps in {:.1} min",
        last.run,
        last.updates,
        last.env_steps,
        curves.minutes[curves.minutes.len() - 1]
    );
    if let Some(&(_, rate)) = curves.success.last() {
        s.push_str(&format!(", last success rate {rate:.2}"));
    }
    if let Some(&(_, rate)) = curves.eval_success.last() {
        s.push_str(&format!(", last evaluation success {rate:.2}"));
    }
    s
}

/// One panel: its y axis and its lines.
struct Panel<'a> {
    y_desc: &'a str,
    y_range: Range<f64>,
    lines: Vec<Line<'a>>,
    /// Shown in the middle of a panel that has no points.
    empty: &'a str,
}

/// One line of a panel; `dots` marks each point too, for series with gaps between points.
struct Line<'a> {
    label: String,
    colour: RGBColor,
    points: &'a [(f64, f64)],
    width: u32,
    dots: bool,
}

/// Renders the figure into an RGB buffer of [`WIDTH`] × [`HEIGHT`].
fn draw(curves: &Curves, title: &str, summary: &str) -> anyhow::Result<Vec<u8>> {
    // Registering again (a second plot in one process) only replaces the same font.
    plotters::style::register_font(FAMILY, FontStyle::Normal, FONT)
        .map_err(|_| anyhow!("the bundled font is not a usable TrueType font"))?;
    let smooth_success = trailing_mean(&curves.success);
    let smooth_eval = trailing_mean(&curves.eval_success);
    let smooth_return = trailing_mean(&curves.episode_return);
    let per_update =
        |colour, points| Line { label: "per update".into(), colour, points, width: 1, dots: true };
    let mean = |colour, points| Line {
        label: format!("mean of last {SMOOTH}"),
        colour,
        points,
        width: 3,
        dots: false,
    };
    let panels = [
        Panel {
            y_desc: "success rate",
            y_range: -0.02..1.02,
            lines: {
                let mut lines =
                    vec![per_update(faded(COLOURS[0]), &curves.success), mean(COLOURS[0], &smooth_success)];
                if !curves.eval_success.is_empty() {
                    lines.push(Line {
                        label: format!("evaluation (mean action), mean of last {SMOOTH}"),
                        colour: COLOURS[2],
                        points: &smooth_eval,
                        width: 3,
                        dots: false,
                    });
                }
                lines
            },
            empty: "no episode ended",
        },
        Panel {
            y_desc: "episode return",
            y_range: padded(curves.episode_return.iter().map(|p| p.1)),
            lines: vec![
                per_update(faded(COLOURS[1]), &curves.episode_return),
                mean(COLOURS[1], &smooth_return),
            ],
            empty: "no episode ended",
        },
        Panel {
            y_desc: "reward per step",
            y_range: padded(curves.terms.iter().flat_map(|(_, p)| p.iter().map(|p| p.1))),
            lines: curves
                .terms
                .iter()
                .enumerate()
                .map(|(i, (name, points))| Line {
                    label: name.clone(),
                    colour: COLOURS[i % COLOURS.len()],
                    points,
                    width: 2,
                    dots: false,
                })
                .collect(),
            empty: "no reward terms",
        },
        Panel {
            y_desc: "policy entropy",
            y_range: padded(curves.entropy.iter().map(|p| p.1)),
            lines: vec![Line {
                label: "entropy".into(),
                colour: COLOURS[4],
                points: &curves.entropy,
                width: 2,
                dots: false,
            }],
            empty: "",
        },
    ];

    let mut rgb = vec![0u8; (WIDTH * HEIGHT * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (WIDTH, HEIGHT)).into_drawing_area();
        root.fill(&WHITE)?;
        let body = root.titled(title, (FAMILY, 32))?;
        let (head, body) = body.split_vertically(34);
        let grey = BLACK.mix(0.7);
        let style =
            TextStyle::from((FAMILY, 20).into_font()).color(&grey).pos(Pos::new(HPos::Center, VPos::Top));
        head.draw(&Text::new(summary.to_owned(), (WIDTH as i32 / 2, 4), style))?;
        // The top panel carries the env-steps axis and the bottom one the minutes axis; the
        // rest of the height is shared evenly so the panels' plots are the same size.
        let (top_axis, bottom_axis) = (50, 60);
        let inner = (body.dim_in_pixel().1 - top_axis - bottom_axis) / panels.len() as u32;
        let breaks: Vec<u32> = (1..panels.len() as u32).map(|i| top_axis + i * inner).collect();
        let areas = body.split_by_breakpoints([] as [u32; 0], breaks);
        let x = curves.x_range();
        for (i, (panel, area)) in panels.iter().zip(&areas).enumerate() {
            let (top, bottom) = (i == 0, i == panels.len() - 1);
            draw_panel(
                area,
                panel,
                curves,
                x.clone(),
                top.then_some(top_axis),
                bottom.then_some(bottom_axis),
            )?;
        }
        root.present()?;
    }
    Ok(rgb)
}

/// Draws one panel into `area`; `top_axis` / `bottom_axis` give the height of the env-steps /
/// minutes axis where this panel carries it.
fn draw_panel(
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    panel: &Panel<'_>,
    curves: &Curves,
    x: Range<f64>,
    top_axis: Option<u32>,
    bottom_axis: Option<u32>,
) -> anyhow::Result<()> {
    let mut chart = ChartBuilder::on(area)
        .margin_left(10)
        .margin_right(40)
        .margin_bottom(if bottom_axis.is_some() { 0 } else { 12 })
        .y_label_area_size(100)
        .x_label_area_size(bottom_axis.unwrap_or(0))
        .top_x_label_area_size(top_axis.unwrap_or(0))
        .build_cartesian_2d(x.clone(), panel.y_range.clone())?;
    // Only the bottom panel labels the minutes: a top label area would repeat them there,
    // over the env steps.
    let (x_places, y_places) = (places(&x), places(&panel.y_range));
    let minutes = |m: &f64| if bottom_axis.is_some() { fixed(*m, x_places) } else { String::new() };
    let y_tick = |v: &f64| if v.abs() >= 1e4 { si(*v) } else { fixed(*v, y_places) };
    let mut mesh = chart.configure_mesh();
    if bottom_axis.is_some() {
        mesh.x_desc("wall-clock time since the learner started (min)");
    }
    mesh.x_labels(X_TICKS)
        .y_labels(6)
        .x_label_formatter(&minutes)
        .y_label_formatter(&y_tick)
        .y_desc(panel.y_desc)
        .label_style((FAMILY, 18))
        .axis_desc_style((FAMILY, 20))
        .light_line_style(WHITE.mix(0.0))
        .bold_line_style(BLACK.mix(0.12))
        .draw()?;
    for line in &panel.lines {
        if line.points.is_empty() {
            continue;
        }
        let style = ShapeStyle::from(&line.colour).stroke_width(line.width);
        chart
            .draw_series(LineSeries::new(line.points.iter().copied(), style))?
            .label(line.label.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], style));
        if line.dots {
            chart.draw_series(line.points.iter().map(|&p| Circle::new(p, 3, line.colour.filled())))?;
        }
    }
    if panel.lines.iter().all(|l| l.points.is_empty()) {
        let middle = ((x.start + x.end) / 2.0, (panel.y_range.start + panel.y_range.end) / 2.0);
        let grey = BLACK.mix(0.5);
        let style =
            TextStyle::from((FAMILY, 22).into_font()).color(&grey).pos(Pos::new(HPos::Center, VPos::Center));
        chart.plotting_area().draw(&Text::new(panel.empty.to_owned(), middle, style))?;
    } else {
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .label_font((FAMILY, 18))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.4))
            .draw()?;
    }
    if top_axis.is_some() {
        // Same range as the minutes axis, so its ticks fall on the same grid lines; only the
        // labels differ: the env steps reached at that time.
        let mut chart = chart.set_secondary_coord(x, panel.y_range.clone());
        let steps = |m: &f64| si(curves.env_steps_at(*m));
        chart
            .configure_secondary_axes()
            .x_labels(X_TICKS)
            .y_labels(0)
            .x_label_formatter(&steps)
            .x_desc("environment steps")
            .label_style((FAMILY, 18))
            .axis_desc_style((FAMILY, 20))
            .draw()?;
    }
    Ok(())
}

/// `c` halfway to white: the per-update points behind their trailing mean.
fn faded(c: RGBColor) -> RGBColor {
    let half = |v: u8| 255 - (255 - v) / 2;
    RGBColor(half(c.0), half(c.1), half(c.2))
}

/// The mean of each point and up to [`SMOOTH`] − 1 before it.
fn trailing_mean(points: &[(f64, f64)]) -> Vec<(f64, f64)> {
    (0..points.len())
        .map(|i| {
            let window = &points[i.saturating_sub(SMOOTH - 1)..=i];
            (points[i].0, window.iter().map(|p| p.1).sum::<f64>() / window.len() as f64)
        })
        .collect()
}

/// The values' range with 5 % room above and below, so no line runs along a frame edge; a
/// constant gets ±0.5 and no values at all −1..1.
fn padded(values: impl Iterator<Item = f64>) -> Range<f64> {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)));
    if lo > hi {
        -1.0..1.0
    } else if hi - lo < 1e-12 {
        lo - 0.5..hi + 0.5
    } else {
        let pad = 0.05 * (hi - lo);
        lo - pad..hi + pad
    }
}

/// Decimal places for the ticks of `range`: about a tenth of its span is the finest step the
/// ticks take, so one place below the span's order of magnitude tells them apart.
fn places(range: &Range<f64>) -> usize {
    let span = (range.end - range.start).abs().max(1e-9);
    (1 - span.log10().floor() as i32).clamp(0, 6) as usize
}

/// `v` to three significant digits with an SI suffix: 286720 → "287k", 2770 → "2.77k".
fn si(v: f64) -> String {
    let (scaled, suffix) = match v.abs() {
        a if a >= 1e9 => (v / 1e9, "G"),
        a if a >= 1e6 => (v / 1e6, "M"),
        a if a >= 1e3 => (v / 1e3, "k"),
        _ => return format!("{v:.0}"),
    };
    let places = match scaled.abs() {
        a if a < 10.0 => 2,
        a if a < 100.0 => 1,
        _ => 0,
    };
    format!("{scaled:.places$}{suffix}")
}

/// `v` with `places` decimals, without the sign of a value that rounds to zero ("-0.00").
fn fixed(v: f64, places: usize) -> String {
    let s = format!("{v:.places$}");
    if s.bytes().all(|b| matches!(b, b'-' | b'0' | b'.')) { s.trim_start_matches('-').to_owned() } else { s }
}

/// Encodes `rgb` as a PNG and writes it over `out` whole or not at all.
fn write_png(out: &Path, rgb: &[u8]) -> anyhow::Result<()> {
    // Encoded in memory first (a few hundred kB): the file then gets one write.
    let mut bytes = Vec::new();
    let mut encoder = png::Encoder::new(&mut bytes, WIDTH, HEIGHT);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder.write_header()?;
    writer.write_image_data(rgb)?;
    writer.finish()?;
    write_atomically(out, &bytes).with_context(|| format!("writing {}", out.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn env_steps_interpolate_between_records() {
        let mut a = Metrics::new("r");
        a.wall_s = 60.0;
        a.env_steps = 1000;
        let mut b = a.clone();
        b.wall_s = 120.0;
        b.env_steps = 3000;
        let c = Curves::new(&[a, b]);
        assert_eq!(c.env_steps_at(1.5), 2000.0);
        assert_eq!(c.env_steps_at(0.0), 1000.0);
        assert_eq!(c.env_steps_at(9.0), 3000.0);
    }

    #[test]
    fn a_resumed_run_keeps_time_increasing() {
        let walls = [30.0, 60.0, 5.0, 35.0];
        let records: Vec<Metrics> =
            walls.iter().map(|&w| Metrics { wall_s: w, ..Metrics::new("r") }).collect();
        assert_eq!(Curves::new(&records).minutes, [0.5, 1.0, 65.0 / 60.0, 95.0 / 60.0]);
    }
}
