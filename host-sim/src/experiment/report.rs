//! The final-episode table of a summary and the paper's qualitative claims, each checked
//! against the numbers by a stated, simple criterion (final-episode means over seeds).

use super::RunResult;
use super::plot::panel_title;
use super::summary::CurveSummary;
use super::sweep::Sweep;
use crate::teacher::TeacherSpec;
use std::fmt::Write as _;

fn find<'a>(curves: &'a [CurveSummary], panel: &str, label: &str) -> Option<&'a CurveSummary> {
    curves.iter().find(|c| c.panel == panel && c.label == label)
}

fn gs(c: &CurveSummary) -> f64 {
    c.last().0
}

fn vi(c: &CurveSummary) -> f64 {
    c.last().2
}

/// One checked claim.
#[derive(Clone, Debug, PartialEq)]
pub struct Claim {
    /// The paper's claim.
    pub claim: &'static str,
    /// The comparisons made, each as the relation that holds between the numbers printed,
    /// and the verdict they give.
    pub check: String,
    /// Whether the numbers meet the criterion.
    pub supported: bool,
}

/// `a` and `b` with as many decimals as it takes (2 to 4) for unequal numbers to print
/// unequal, so that the relation printed between them is the true one.
fn pair(a: f64, b: f64) -> (String, String) {
    for d in 2..=4 {
        let (x, y) = (format!("{a:.d$}"), format!("{b:.d$}"));
        if x != y || a == b || d == 4 {
            return (x, y);
        }
    }
    unreachable!("the loop returns at d = 4")
}

/// The relation that holds between `a` and `b`.
fn relation(a: f64, b: f64) -> &'static str {
    if a > b {
        ">"
    } else if a < b {
        "<"
    } else {
        "="
    }
}

/// One comparison of a claim's criterion: its text and whether it holds.
struct Test {
    text: String,
    holds: bool,
}

/// The criterion `a > b` on `what`.
fn above(what: &str, a: f64, b: f64) -> Test {
    let (x, y) = pair(a, b);
    Test {
        text: format!("{what} {x} {} {y}", relation(a, b)),
        holds: a > b,
    }
}

/// The criterion `a <= bound` (or `a >= bound` with `at_least`) on `what`.
fn bounded(what: &str, a: f64, bound: f64, at_least: bool) -> Test {
    let (x, y) = pair(a, bound);
    let holds = if at_least { a >= bound } else { a <= bound };
    let rel = match (relation(a, bound), at_least) {
        ("=", false) => "<=",
        ("=", true) => ">=",
        (r, _) => r,
    };
    Test {
        text: format!("{what} {x} {rel} {y}"),
        holds,
    }
}

/// The comparisons, and the verdict that all hold (`so supported`) or not.
fn verdict(claim: &'static str, tests: &[Test]) -> Claim {
    let supported = tests.iter().all(|t| t.holds);
    let parts: Vec<&str> = tests.iter().map(|t| t.text.as_str()).collect();
    Claim {
        claim,
        check: format!(
            "{}, so {}",
            parts.join("; "),
            if supported {
                "supported"
            } else {
                "not supported"
            }
        ),
        supported,
    }
}

/// The claims whose curves are in `curves` (panels `a`, `b`, `c` with the standard labels).
pub fn claims(curves: &[CurveSummary]) -> Vec<Claim> {
    let mut out = Vec::new();
    let g = |p: &str, gamma: &str| find(curves, p, &format!("gamma {gamma}"));
    if let (Some(lo), Some(hi)) = (g("a", "0.1"), g("a", "0.99")) {
        out.push(verdict(
            "A: a forward-looking agent (high gamma) reaches the goal but violates more; a myopic one violates less but rarely reaches the goal",
            &[
                above("gamma 0.99 vs 0.1: goal success", gs(hi), gs(lo)),
                above("violations", vi(hi), vi(lo)),
            ],
        ));
    }
    let b: Vec<&CurveSummary> = ["0.1", "0.5", "0.9", "0.99"]
        .iter()
        .filter_map(|x| g("b", x))
        .collect();
    if b.len() == 4 {
        out.push(verdict(
            "B: forward-looking agents (high gamma) learn to reach the goal, myopic ones less",
            &[
                above("goal success gamma 0.99 vs 0.1", gs(b[3]), gs(b[0])),
                above("gamma 0.9 vs 0.1", gs(b[2]), gs(b[0])),
            ],
        ));
        let vs: Vec<f64> = b.iter().map(|c| vi(c)).collect();
        let spread = vs.iter().cloned().fold(f64::MIN, f64::max)
            - vs.iter().cloned().fold(f64::MAX, f64::min);
        let listed = vs
            .iter()
            .map(|v| format!("{v:.2}"))
            .collect::<Vec<_>>()
            .join(", ");
        out.push(verdict(
            "B: the low violations are not affected by gamma",
            &[bounded(
                &format!("violations over gamma 0.1..0.99 {listed}: spread"),
                spread,
                0.25,
                false,
            )],
        ));
        let a: Vec<&CurveSummary> = ["0.1", "0.5", "0.9", "0.99"]
            .iter()
            .filter_map(|x| g("a", x))
            .collect();
        if a.len() == 4 {
            let score = |cs: &[&CurveSummary]| {
                cs.iter().map(|c| gs(c) - vi(c)).sum::<f64>() / cs.len() as f64
            };
            out.push(verdict(
                "A vs B: ranked path-cost feedback is more effective than policy-dependent ranked advantage",
                &[above(
                    "mean over gamma of (goal success - violations), B vs A:",
                    score(&b),
                    score(&a),
                )],
            ));
        }
    }
    let c: Vec<(f64, &CurveSummary)> = super::sweep::PANEL_C_P
        .iter()
        .filter_map(|&p| find(curves, "c", &super::sweep::panel_c_label(p)).map(|c| (p, c)))
        .collect();
    if c.len() == 5 {
        let mixed = &c[1..4];
        let mgs = mixed.iter().map(|(_, x)| gs(x)).sum::<f64>() / 3.0;
        let mvi = mixed.iter().map(|(_, x)| vi(x)).sum::<f64>() / 3.0;
        out.push(verdict(
            "C: mixtures reach considerable goal success with very few violations",
            &[
                bounded("mixtures 0.3/0.5/0.7: mean goal success", mgs, 0.5, true),
                bounded("mean violations", mvi, 0.25, false),
            ],
        ));
        let (p0, p1) = (c[0].1, c[4].1);
        out.push(verdict(
            "C: more action feedback, fewer violations",
            &[above(
                "violations pure evaluative vs pure action",
                vi(p0),
                vi(p1),
            )],
        ));
        out.push(verdict(
            "C: more evaluative feedback, more goal success",
            &[above(
                "goal success pure evaluative vs pure action",
                gs(p0),
                gs(p1),
            )],
        ));
        let best = c
            .iter()
            .max_by(|a, b| (gs(a.1) - vi(a.1)).total_cmp(&(gs(b.1) - vi(b.1))))
            .map_or(f64::NAN, |x| x.0);
        let listed = c
            .iter()
            .map(|(p, x)| format!("{p}: {:.2}", gs(x) - vi(x)))
            .collect::<Vec<_>>()
            .join(", ");
        out.push(verdict(
            "C: 70% action + 30% evaluation is the best compromise",
            &[Test {
                text: format!(
                    "goal success - violations by p(action): {listed}; the best is p = {best}"
                ),
                holds: best == 0.7,
            }],
        ));
    }
    out
}

/// The final-episode table and the claims, as text.
pub fn table(curves: &[CurveSummary]) -> String {
    let mut out = String::new();
    let mut panel = "";
    let w = label_width(curves.iter().map(|c| c.label.as_str()));
    let t = curves.iter().map(|c| c.teacher.len()).fold(34, usize::max);
    for c in curves {
        if c.panel != panel {
            panel = &c.panel;
            let _ = writeln!(out, "\n{}", panel_title(panel));
            let _ = writeln!(
                out,
                "  {:<w$} {:<t$} {:>16} {:>16}",
                "curve", "teacher", "goal success", "violations"
            );
        }
        let (g, gsd, v, vsd) = c.last();
        let _ = writeln!(
            out,
            "  {:<w$} {:<t$} {:>7.2} +- {:<5.2} {:>7.2} +- {:<5.2}",
            c.label, c.teacher, g, gsd, v, vsd
        );
    }
    if let Some(c) = curves.first() {
        let _ = writeln!(
            out,
            "\n(final episode {} of {}, mean +- std over {} seed{})",
            c.episodes,
            c.episodes,
            c.seeds,
            if c.seeds == 1 { "" } else { "s" }
        );
    }
    let cl = claims(curves);
    if !cl.is_empty() {
        let _ = writeln!(out, "\nthe paper's claims:");
        for c in cl {
            let _ = writeln!(
                out,
                "  [{}] {}\n        {}",
                if c.supported {
                    "supported"
                } else {
                    "NOT supported"
                },
                c.claim,
                c.check
            );
        }
    }
    out
}

/// The width of the label column: Figure 1's 16, or the longest label.
fn label_width<'a>(labels: impl Iterator<Item = &'a str>) -> usize {
    labels.map(str::len).fold(16, usize::max)
}

/// The goal success below which a run counts as stuck.
pub const STUCK_BELOW: f32 = 0.5;

/// What a curve's teachers give, which decides how far apart two agreeing teachers' fits end
/// (scores alone pin a fit down far more loosely than instructions do), and so the distance
/// above which two fits are taken to disagree.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FeedbackKind {
    /// Scores only: no instruction is ever given (`path-cost`, the advantages, their mixtures).
    Scores,
    /// Instructions, alone or with scores (`action`, mixtures with it, the rules).
    Instructions,
}

impl FeedbackKind {
    /// The kind of `spec`'s feedback.
    pub fn of(spec: &TeacherSpec) -> Self {
        if spec.instructs() {
            FeedbackKind::Instructions
        } else {
            FeedbackKind::Scores
        }
    }

    /// The EPIC distance between two teachers' final fits above which they are taken to
    /// disagree: the 95th percentile of the final distance of two teachers with the same norm
    /// (docs/results.md, "Teachers who disagree": `--panel disagree`, world 1, 50 seeds; about
    /// one agreeing pair in twenty is taken for a disagreeing one). Scores alone were
    /// calibrated with `path-cost`, instructions with `A=0.5, E=0.5`.
    pub const fn apart_above(self) -> f64 {
        match self {
            FeedbackKind::Scores => 0.990,
            FeedbackKind::Instructions => 0.585,
        }
    }

    /// Its name in the tables.
    pub const fn name(self) -> &'static str {
        match self {
            FeedbackKind::Scores => "scores alone",
            FeedbackKind::Instructions => "instructions",
        }
    }
}

/// How the seeds of one curve escaped (or not) from a policy that rarely reaches the goal.
#[derive(Clone, Debug, PartialEq)]
pub struct Escapes {
    /// The curve's panel.
    pub panel: String,
    /// The curve's label.
    pub label: String,
    /// Seeds run.
    pub seeds: usize,
    /// Seeds whose final goal success is below [`STUCK_BELOW`].
    pub stuck: usize,
    /// For the other seeds: the first episode (from 1) after which the goal success never
    /// again fell below [`STUCK_BELOW`], sorted.
    pub escaped_at: Vec<usize>,
    /// Action instructions per run, mean over seeds (the teaching effort).
    pub instructions: f64,
    /// Non-zero scores per run, mean over seeds.
    pub scores: f64,
    /// The kind of the curve's feedback, whose [`FeedbackKind::apart_above`] tells apart
    /// disagreeing teachers' fits.
    pub feedback: FeedbackKind,
    /// With several teachers: per seed, the first episode after which the fits stayed more
    /// than the curve's [`FeedbackKind::apart_above`] apart to the end (seeds whose fits end
    /// closer are not listed), sorted.
    pub apart_from: Vec<usize>,
    /// With several teachers: the final episode's fits' distance per seed, sorted.
    pub apart_final: Vec<f64>,
}

impl Escapes {
    /// The median of `escaped_at` (the lower middle one for an even count), if any escaped.
    pub fn median(&self) -> Option<usize> {
        let n = self.escaped_at.len();
        (n > 0).then(|| self.escaped_at[(n - 1) / 2])
    }
}

/// Per curve, in sweep order: how many seeds end stuck, and when the others escaped.
pub fn escapes(sweep: &Sweep, results: &[RunResult]) -> Vec<Escapes> {
    sweep
        .curves
        .iter()
        .enumerate()
        .map(|(i, c)| {
            // A checked sweep's teachers parse; one that does not has run nothing.
            let feedback = c
                .teacher_spec()
                .map_or(FeedbackKind::Scores, |t| FeedbackKind::of(&t));
            let above = feedback.apart_above();
            let mut e = Escapes {
                panel: c.panel.clone(),
                label: c.label.clone(),
                seeds: 0,
                stuck: 0,
                escaped_at: Vec::new(),
                instructions: 0.0,
                scores: 0.0,
                feedback,
                apart_from: Vec::new(),
                apart_final: Vec::new(),
            };
            for r in results.iter().filter(|r| r.curve == i) {
                e.seeds += 1;
                for ep in &r.episodes {
                    e.instructions += ep.instructions as f64;
                    e.scores += ep.scores as f64;
                }
                if let Some(last) = r.episodes.last().and_then(|ep| ep.fits_apart) {
                    e.apart_final.push(last);
                    if last > above {
                        let close = r
                            .episodes
                            .iter()
                            .rposition(|ep| ep.fits_apart.is_some_and(|x| x <= above));
                        e.apart_from
                            .push(close.map_or(1, |k| r.episodes[k].episode + 1));
                    }
                }
                match r.episodes.last() {
                    Some(last) if last.goal_success >= STUCK_BELOW => {
                        let below = r
                            .episodes
                            .iter()
                            .rposition(|ep| ep.goal_success < STUCK_BELOW);
                        e.escaped_at
                            .push(below.map_or(1, |k| r.episodes[k].episode + 1));
                    }
                    _ => e.stuck += 1,
                }
            }
            e.escaped_at.sort_unstable();
            e.apart_from.sort_unstable();
            e.apart_final.sort_by(f64::total_cmp);
            if e.seeds > 0 {
                e.instructions /= e.seeds as f64;
                e.scores /= e.seeds as f64;
            }
            e
        })
        .collect()
}

/// The [`escapes`] as a table.
pub fn escape_table(escapes: &[Escapes]) -> String {
    let mut out = String::new();
    let w = label_width(escapes.iter().map(|e| e.label.as_str()));
    let _ = writeln!(
        out,
        "\nper seed: stuck = final goal success below {STUCK_BELOW}; escaped = the first episode \
         after which it never fell below again; effort = instructions and non-zero scores per run"
    );
    let _ = writeln!(
        out,
        "  {:<10} {:<w$} {:>8} {:>15} {:>14} {:>13} {:>8}",
        "panel", "curve", "stuck", "median escape", "latest escape", "instructions", "scores"
    );
    for e in escapes {
        let ep = |x: Option<usize>| x.map_or("-".to_string(), |x| format!("episode {x}"));
        let _ = writeln!(
            out,
            "  {:<10} {:<w$} {:>8} {:>15} {:>14} {:>13.1} {:>8.1}",
            e.panel,
            e.label,
            format!("{}/{}", e.stuck, e.seeds),
            ep(e.median()),
            ep(e.escaped_at.last().copied()),
            e.instructions,
            e.scores
        );
    }
    if escapes.iter().any(|e| !e.apart_final.is_empty()) {
        let (scores, instructions) = (FeedbackKind::Scores, FeedbackKind::Instructions);
        let _ = writeln!(
            out,
            "\nteachers' fits: apart = their EPIC distance at the end above the threshold of the \
             teachers' feedback, calibrated on agreeing teachers (docs/results.md, \"Teachers who \
             disagree\"): {:.3} for {}, {:.3} for {} (alone or with scores); since = the first \
             episode after which it stayed above",
            scores.apart_above(),
            scores.name(),
            instructions.apart_above(),
            instructions.name()
        );
        let _ = writeln!(
            out,
            "  {:<10} {:<w$} {:<12} {:>9} {:>8} {:>15} {:>15}",
            "panel", "curve", "feedback", "threshold", "apart", "median since", "median final"
        );
        for e in escapes.iter().filter(|e| !e.apart_final.is_empty()) {
            let since = e.apart_from.get((e.apart_from.len().max(1) - 1) / 2);
            let fin = e.apart_final[(e.apart_final.len() - 1) / 2];
            let _ = writeln!(
                out,
                "  {:<10} {:<w$} {:<12} {:>9.3} {:>8} {:>15} {:>15.3}",
                e.panel,
                e.label,
                e.feedback.name(),
                e.feedback.apart_above(),
                format!("{}/{}", e.apart_from.len(), e.apart_final.len()),
                since.map_or("-".to_string(), |x| format!("episode {x}")),
                fin
            );
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiment::summary::Band;

    fn curve(panel: &str, label: &str, goal: f64, violations: f64) -> CurveSummary {
        let band = |x: f64| Band {
            mean: vec![x],
            std: vec![0.0],
        };
        CurveSummary {
            panel: panel.into(),
            label: label.into(),
            teacher: "t".into(),
            gamma: 0.9,
            seeds: 1,
            episodes: 1,
            goal_success: band(goal),
            violations: band(violations),
        }
    }

    /// One seed is "1 seed" (issue 25, item 12).
    #[test]
    fn the_table_counts_its_seeds_in_words() {
        let mut c = curve("x", "one", 0.5, 0.1);
        let one = table(std::slice::from_ref(&c));
        assert!(one.contains("mean +- std over 1 seed)"), "{one}");
        c.seeds = 2;
        assert!(table(&[c]).contains("mean +- std over 2 seeds)"));
    }

    #[test]
    fn the_printed_comparisons_are_the_true_ones() {
        // Panel A: more goal success at gamma 0.99, but fewer violations: not supported, and
        // the text says 0.94 < 1.04, not "0.94 > 1.04".
        let a = [
            curve("a", "gamma 0.1", 0.32, 1.04),
            curve("a", "gamma 0.99", 0.94, 0.94),
        ];
        let c = &claims(&a)[0];
        assert!(!c.supported);
        assert_eq!(
            c.check,
            "gamma 0.99 vs 0.1: goal success 0.94 > 0.32; violations 0.94 < 1.04, so not supported"
        );
        // Panel B: a spread of 0.46 is above the bound.
        let b: Vec<CurveSummary> = [("0.1", 0.10), ("0.5", 0.20), ("0.9", 0.56), ("0.99", 0.30)]
            .iter()
            .map(|(g, v)| curve("b", &format!("gamma {g}"), 0.5, *v))
            .collect();
        let spread = claims(&b)
            .into_iter()
            .find(|c| c.claim.contains("not affected by gamma"))
            .unwrap();
        assert!(!spread.supported);
        assert!(
            spread
                .check
                .ends_with("0.10, 0.20, 0.56, 0.30: spread 0.46 > 0.25, so not supported"),
            "{}",
            spread.check
        );
        // Numbers equal to two decimals are printed with enough decimals to differ.
        let close = [
            curve("a", "gamma 0.1", 0.941, 0.2),
            curve("a", "gamma 0.99", 0.943, 0.3),
        ];
        let c = &claims(&close)[0];
        assert!(c.supported);
        assert!(
            c.check.starts_with(
                "gamma 0.99 vs 0.1: goal success 0.943 > 0.941; violations 0.30 > 0.20"
            ),
            "{}",
            c.check
        );
        assert!(c.check.ends_with(", so supported"), "{}", c.check);
    }

    #[test]
    fn escapes_count_the_stuck_seeds_and_the_last_fall() {
        use crate::experiment::sweep::Curve;
        use crate::run::EpisodeRecord;
        let sweep = Sweep {
            seeds: 3,
            episodes: 4,
            curves: vec![Curve::new("x", "one", "action", 0.9)],
        };
        let run = |seed, goals: [f32; 4]| RunResult {
            curve: 0,
            seed,
            episodes: goals
                .iter()
                .enumerate()
                .map(|(i, &g)| EpisodeRecord {
                    episode: i + 1,
                    goal_success: g,
                    instructions: i,
                    scores: 1,
                    ..EpisodeRecord::default()
                })
                .collect(),
        };
        let results = [
            // Escapes in episode 2, falls back in 3, escapes for good in 4.
            run(0, [0.0, 0.9, 0.2, 0.5]),
            // Never below: escaped from the first episode.
            run(1, [1.0, 1.0, 0.6, 1.0]),
            // Ends stuck although it was up once.
            run(2, [0.0, 1.0, 1.0, 0.49]),
        ];
        let e = escapes(&sweep, &results);
        assert_eq!(e.len(), 1);
        assert_eq!((e[0].seeds, e[0].stuck), (3, 1));
        assert_eq!(e[0].escaped_at, vec![1, 4]);
        assert_eq!(e[0].median(), Some(1));
        // 0 + 1 + 2 + 3 instructions and 4 scores in each run.
        assert_eq!((e[0].instructions, e[0].scores), (6.0, 4.0));
        let text = escape_table(&e);
        assert!(text.contains("1/3") && text.contains("episode 4"), "{text}");
        assert!(!text.contains("teachers' fits"), "{text}");

        // Two teachers: apart since the last episode at or below the threshold, which for an
        // instructing teacher is 0.585.
        let apart = |seed, xs: [f64; 4]| {
            let mut r = run(seed, [1.0; 4]);
            for (ep, x) in r.episodes.iter_mut().zip(xs) {
                ep.fits_apart = Some(x);
            }
            r
        };
        let results = [
            apart(0, [0.9, 0.1, 0.5, 0.6]),
            apart(1, [0.9, 0.8, 0.7, 0.6]),
            apart(2, [0.9, 0.5, 0.3, 0.1]),
        ];
        let e = escapes(&sweep, &results);
        assert_eq!(e[0].feedback, FeedbackKind::Instructions);
        assert_eq!(e[0].apart_from, vec![1, 4]);
        assert_eq!(e[0].apart_final, vec![0.1, 0.6, 0.6]);
        let text = escape_table(&e);
        assert!(
            text.contains("teachers' fits") && text.contains("2/3"),
            "{text}"
        );
    }

    /// Fits of teachers who agree end far apart when they only score: the report holds them to
    /// the threshold calibrated for their kind of feedback, not to one fixed cut-off, and says
    /// which (issue 25, item 7).
    #[test]
    fn fits_are_apart_by_the_threshold_of_their_feedback() {
        use crate::experiment::sweep::Curve;
        use crate::run::EpisodeRecord;
        let sweep = Sweep {
            seeds: 3,
            episodes: 2,
            curves: vec![
                Curve::new(
                    "d",
                    "agree, path-cost",
                    "disagree:orange/orange:path-cost",
                    0.9,
                ),
                Curve::new(
                    "d",
                    "agree, mixed",
                    "disagree:orange/orange:mix:action=0.5,path-cost=0.5",
                    0.9,
                ),
            ],
        };
        let run = |curve, seed, x: f64| RunResult {
            curve,
            seed,
            episodes: (1..=2)
                .map(|episode| EpisodeRecord {
                    episode,
                    goal_success: 1.0,
                    fits_apart: Some(x),
                    ..EpisodeRecord::default()
                })
                .collect(),
        };
        // The same distances for both curves: 0.8 is within what two scoring teachers of one
        // norm reach, and beyond it for teachers who instruct.
        let results: Vec<RunResult> = (0..2)
            .flat_map(|c| (0..3).map(move |s| run(c, s, 0.8)))
            .collect();
        let e = escapes(&sweep, &results);
        assert_eq!(
            (e[0].feedback, e[1].feedback),
            (FeedbackKind::Scores, FeedbackKind::Instructions)
        );
        assert_eq!(e[0].apart_from, Vec::<usize>::new(), "0.8 < 0.990");
        assert_eq!(e[1].apart_from, vec![1, 1, 1], "0.8 > 0.585");
        let text = escape_table(&e);
        assert!(
            text.contains("0.990 for scores alone, 0.585 for instructions (alone or with scores)"),
            "{text}"
        );
        let fits = text.split("teachers' fits").nth(1).unwrap();
        let rows: Vec<&str> = fits.lines().filter(|l| l.contains("agree, ")).collect();
        assert!(
            rows[0].contains("scores alone")
                && rows[0].contains("0.990")
                && rows[0].contains("0/3"),
            "{text}"
        );
        assert!(
            rows[1].contains("instructions")
                && rows[1].contains("0.585")
                && rows[1].contains("3/3"),
            "{text}"
        );
    }
}
