//! SVG plots like the paper's Figure 1: per panel, deterministic goal success (left) and
//! violations (right) against the episode, one mean line per curve with a band of
//! +-0.25 standard deviations, a legend and axis labels. plotters' SVG backend writes text as
//! SVG `<text>` elements (no font files needed; sizes are estimated for layout).

use super::summary::{Band, CurveSummary};
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// A panel that could not be plotted.
#[derive(Debug, thiserror::Error)]
#[error("cannot plot {}: {message}", path.display())]
pub struct PlotError {
    /// The SVG file.
    pub path: PathBuf,
    /// What plotters said.
    pub message: String,
}

/// The half-width of the shaded band in standard deviations (the paper's 0.25).
pub const BAND: f64 = 0.25;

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

/// The title of a panel: the paper's for `a`, `b`, `c`, the name otherwise.
pub fn panel_title(panel: &str) -> String {
    match panel {
        "a" => "A. Policy-dependent forward-looking ranked advantage".into(),
        "b" => "B. Policy-independent myopic ranked path-cost".into(),
        "c" => "C. Mixed policy-independent action-based and myopic ranked path-cost".into(),
        other => other.into(),
    }
}

/// The file a panel is plotted into.
pub fn panel_file(dir: &Path, panel: &str) -> PathBuf {
    let safe: String = panel
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect();
    dir.join(format!("panel-{safe}.svg"))
}

/// Plots every panel of `curves` into `dir`; returns the files written.
pub fn plot_all(dir: &Path, curves: &[CurveSummary]) -> Result<Vec<PathBuf>, PlotError> {
    let mut panels: Vec<&str> = Vec::new();
    for c in curves {
        if !panels.contains(&c.panel.as_str()) {
            panels.push(&c.panel);
        }
    }
    let mut files = Vec::new();
    for p in panels {
        let of: Vec<&CurveSummary> = curves.iter().filter(|c| c.panel == p).collect();
        let file = panel_file(dir, p);
        plot_panel(&file, &panel_title(p), &of).map_err(|message| PlotError {
            path: file.clone(),
            message,
        })?;
        files.push(file);
    }
    Ok(files)
}

/// Plots one panel; an error is plotters' message (the caller adds the file).
fn plot_panel(file: &Path, title: &str, curves: &[&CurveSummary]) -> Result<(), String> {
    let root = SVGBackend::new(file, (1100, 420)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let root = root
        .titled(title, ("sans-serif", 20))
        .map_err(|e| e.to_string())?;
    let halves = root.split_evenly((1, 2));
    let vmax = curves
        .iter()
        .flat_map(|c| c.violations.mean.iter().zip(&c.violations.std))
        .map(|(m, s)| m + BAND * s)
        .fold(0.5f64, f64::max);
    let vmax = (vmax * 1.1 * 10.0).ceil() / 10.0;
    let pick_gs = |c: &CurveSummary| c.goal_success.clone();
    let pick_vi = |c: &CurveSummary| c.violations.clone();
    draw_chart(
        &halves[0],
        "Deterministic goal success",
        "goal success",
        1.0,
        curves,
        &pick_gs,
    )?;
    draw_chart(
        &halves[1],
        "Deterministic violations",
        "violations",
        vmax,
        curves,
        &pick_vi,
    )?;
    root.present().map_err(|e| e.to_string())?;
    Ok(())
}

fn draw_chart(
    area: &DrawingArea<SVGBackend<'_>, plotters::coord::Shift>,
    caption: &str,
    y_desc: &str,
    ymax: f64,
    curves: &[&CurveSummary],
    pick: &dyn Fn(&CurveSummary) -> Band,
) -> Result<(), String> {
    let err = |e: DrawingAreaErrorKind<_>| e.to_string();
    let episodes = curves.iter().map(|c| c.episodes).max().unwrap_or(1).max(2);
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 16))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(1f64..episodes as f64, 0f64..ymax)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("episode")
        // Episodes are whole numbers.
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_desc(y_desc)
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(err)?;
    for (i, c) in curves.iter().enumerate() {
        let colour = COLOURS[i % COLOURS.len()];
        let b = pick(c);
        let xs = (1..=b.mean.len()).map(|e| e as f64);
        let mut poly: Vec<(f64, f64)> = xs
            .clone()
            .zip(b.mean.iter().zip(&b.std))
            .map(|(x, (m, s))| (x, (m + BAND * s).min(ymax)))
            .collect();
        let mut lower: Vec<(f64, f64)> = xs
            .clone()
            .zip(b.mean.iter().zip(&b.std))
            .map(|(x, (m, s))| (x, (m - BAND * s).max(0.0)))
            .collect();
        lower.reverse();
        poly.extend(lower);
        chart
            .draw_series(std::iter::once(Polygon::new(
                poly,
                colour.mix(0.18).filled(),
            )))
            .map_err(err)?;
        chart
            .draw_series(LineSeries::new(
                xs.zip(b.mean.iter().copied()),
                colour.stroke_width(2),
            ))
            .map_err(err)?
            .label(c.label.clone())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
            });
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.5))
        .position(SeriesLabelPosition::UpperRight)
        .label_font(("sans-serif", 13))
        .draw()
        .map_err(err)?;
    Ok(())
}
