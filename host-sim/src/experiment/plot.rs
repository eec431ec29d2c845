//! SVG plots like the paper's Figure 1: per panel, deterministic goal success (left) and
//! violations (right) against the episode, one mean line per curve with a band of
//! +-0.25 standard deviations, a legend and axis labels. plotters' SVG backend writes text as
//! SVG `<text>` elements (no font files needed; sizes are estimated for layout).

use super::summary::{Band, CurveSummary};
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// A panel that could not be plotted.
#[derive(Debug, thiserror::Error)]
#[error("cannot plot {}", path.display())]
pub struct PlotError {
    /// The SVG file.
    pub path: PathBuf,
    /// What plotters said.
    #[source]
    pub source: DrawError,
}

/// An error of plotters' SVG backend (whose own errors are I/O errors).
pub type DrawError = DrawingAreaErrorKind<std::io::Error>;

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
        "systematic" => "Feedback kind chosen by rule, beside random mixtures".into(),
        "traces" => "Panels A and B (gamma 0.9) with eligibility traces of scores (8 steps)".into(),
        "disagree" => "Two teachers taking turns, with the same or with different norms".into(),
        "size" => "Generated worlds of growing size (random:RxC:1)".into(),
        "norms" => "16 x 16 generated worlds of 5 to 16 features (random:16x16:1:F)".into(),
        "follow" => {
            "Panel C's instructed curves: the agent takes its announced or the instructed action"
                .into()
        }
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
        plot_panel(&file, &panel_title(p), &of).map_err(|source| PlotError {
            path: file.clone(),
            source,
        })?;
        files.push(file);
    }
    Ok(files)
}

/// Plots one chart into `file`: of each curve, the band `pick` chooses (mean line, +-0.25
/// standard deviations shaded), from 0 to `ymax` (at least the bands' top), with `title`
/// and the legend below.
pub fn plot_chart(
    file: &Path,
    title: &str,
    y_desc: &str,
    ymax: f64,
    curves: &[&CurveSummary],
    pick: &dyn Fn(&CurveSummary) -> Band,
) -> Result<(), PlotError> {
    let top = curves
        .iter()
        .flat_map(|c| {
            let b = pick(c);
            b.mean
                .iter()
                .zip(&b.std)
                .map(|(m, s)| m + BAND * s)
                .collect::<Vec<_>>()
        })
        .fold(ymax, f64::max);
    let draw = || -> Result<(), DrawError> {
        let root = SVGBackend::new(file, (640, 460)).into_drawing_area();
        root.fill(&WHITE)?;
        let root = root.titled(title, ("sans-serif", 20))?;
        let (chart, legend) = root.split_vertically(root.dim_in_pixel().1.saturating_sub(40));
        draw_legend(&legend, curves)?;
        draw_chart(&chart, "", y_desc, top, curves, pick)?;
        root.present()?;
        Ok(())
    };
    draw().map_err(|source| PlotError {
        path: file.to_path_buf(),
        source,
    })
}

/// Plots one panel; an error is plotters' (the caller adds the file).
fn plot_panel(file: &Path, title: &str, curves: &[&CurveSummary]) -> Result<(), DrawError> {
    let root = SVGBackend::new(file, (1100, 460)).into_drawing_area();
    root.fill(&WHITE)?;
    let root = root.titled(title, ("sans-serif", 20))?;
    // One legend for both charts, in a strip of its own below them: inside a chart it covered
    // curves (panel C's rise into every corner).
    let (charts, legend) = root.split_vertically(root.dim_in_pixel().1.saturating_sub(40));
    draw_legend(&legend, curves)?;
    let halves = charts.split_evenly((1, 2));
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
    root.present()?;
    Ok(())
}

fn draw_chart(
    area: &DrawingArea<SVGBackend<'_>, plotters::coord::Shift>,
    caption: &str,
    y_desc: &str,
    ymax: f64,
    curves: &[&CurveSummary],
    pick: &dyn Fn(&CurveSummary) -> Band,
) -> Result<(), DrawError> {
    let episodes = curves.iter().map(|c| c.episodes).max().unwrap_or(1).max(2);
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 16))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(1f64..episodes as f64, 0f64..ymax)?;
    chart
        .configure_mesh()
        .x_desc("episode")
        // Episodes are whole numbers: at most one label each (plotters' 11 by default, which
        // a study's few episodes repeated: 1 1 1 2 2 ...).
        .x_labels(episodes.min(11))
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_desc(y_desc)
        .light_line_style(WHITE.mix(0.0))
        .draw()?;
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
        chart.draw_series(std::iter::once(Polygon::new(
            poly,
            colour.mix(0.18).filled(),
        )))?;
        chart.draw_series(LineSeries::new(
            xs.zip(b.mean.iter().copied()),
            colour.stroke_width(2),
        ))?;
    }
    Ok(())
}

/// The curves' colours and labels in a row, centred in `area`.
fn draw_legend(
    area: &DrawingArea<SVGBackend<'_>, plotters::coord::Shift>,
    curves: &[&CurveSummary],
) -> Result<(), DrawError> {
    let font = ("sans-serif", 13).into_font();
    // About 7 pixels a character at 13 px, a 20-pixel line and gaps per entry.
    let widths: Vec<i32> = curves
        .iter()
        .map(|c| 20 + 6 + 7 * c.label.chars().count() as i32 + 24)
        .collect();
    let (w, h) = area.dim_in_pixel();
    let mut x = (w as i32 - widths.iter().sum::<i32>()).max(0) / 2;
    let y = h as i32 / 2;
    for (i, (c, width)) in curves.iter().zip(&widths).enumerate() {
        let colour = COLOURS[i % COLOURS.len()];
        area.draw(&PathElement::new(
            vec![(x, y), (x + 20, y)],
            colour.stroke_width(3),
        ))?;
        area.draw_text(&c.label, &font.color(&BLACK), (x + 26, y - 7))?;
        x += width;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every `<text>` of an SVG: its y and its content.
    fn texts(svg: &str) -> Vec<(f64, String)> {
        svg.split("<text ")
            .skip(1)
            .filter_map(|t| {
                let y = t.split("y=\"").nth(1)?.split('"').next()?.parse().ok()?;
                let body = t.split('>').nth(1)?.split("</text").next()?.trim();
                Some((y, body.to_string()))
            })
            .collect()
    }

    #[test]
    fn the_legend_is_below_the_charts_and_episodes_are_whole_numbers() {
        let curve = |label: &str, x: f64| CurveSummary {
            panel: "c".into(),
            label: label.into(),
            teacher: "t".into(),
            gamma: 0.9,
            seeds: 1,
            episodes: 30,
            goal_success: Band {
                mean: vec![x; 30],
                std: vec![0.1; 30],
            },
            violations: Band {
                mean: vec![x / 2.0; 30],
                std: vec![0.1; 30],
            },
        };
        let dir = std::env::temp_dir().join(format!("tutelage-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let files = plot_all(&dir, &[curve("A=1, E=0", 0.9), curve("A=0, E=1", 0.1)]).unwrap();
        let svg = std::fs::read_to_string(&files[0]).unwrap();
        std::fs::remove_dir_all(&dir).ok();
        let t = texts(&svg);
        let axis_bottom = t
            .iter()
            .filter(|(_, s)| s == "episode")
            .map(|(y, _)| *y)
            .fold(f64::MIN, f64::max);
        for label in ["A=1, E=0", "A=0, E=1"] {
            let (y, _) = t.iter().find(|(_, s)| s == label).expect(label);
            assert!(
                *y > axis_bottom,
                "{label} at y {y}, above the axes' {axis_bottom}"
            );
        }
        // The episode axis (the tick labels on the row of "10"): whole numbers, never "10.0".
        let (row, _) = t
            .iter()
            .find(|(_, s)| s == "10")
            .expect("a tick at episode 10");
        let ticks: Vec<&String> = t.iter().filter(|(y, _)| y == row).map(|(_, s)| s).collect();
        assert!(ticks.len() >= 5, "{ticks:?}");
        assert!(ticks.iter().all(|s| s.parse::<u32>().is_ok()), "{ticks:?}");
    }

    /// A panel that cannot be written says which file, and keeps plotters' error (the I/O
    /// error under it) as its cause instead of a copy of its text.
    #[test]
    fn a_plot_that_cannot_be_written_names_the_file_and_keeps_the_cause() {
        let dir = std::env::temp_dir()
            .join(format!("tutelage-plot-missing-{}", std::process::id()))
            .join("no-such-folder");
        let curve = CurveSummary {
            panel: "b".into(),
            label: "A=0, E=1".into(),
            teacher: "t".into(),
            gamma: 0.9,
            seeds: 1,
            episodes: 3,
            goal_success: Band {
                mean: vec![0.5; 3],
                std: vec![0.1; 3],
            },
            violations: Band {
                mean: vec![0.2; 3],
                std: vec![0.1; 3],
            },
        };
        let e = plot_all(&dir, &[curve]).unwrap_err();
        assert_eq!(e.path, dir.join("panel-b.svg"));
        assert_eq!(e.to_string(), format!("cannot plot {}", e.path.display()));
        let cause = std::error::Error::source(&e).expect("plotters' error as the cause");
        assert!(
            matches!(&e.source, DrawingAreaErrorKind::BackendError(_)),
            "{cause}"
        );
    }
}
