//! The final-episode table of a summary and the paper's qualitative claims, each checked
//! against the numbers by a stated, simple criterion (final-episode means over seeds).

use super::plot::panel_title;
use super::summary::CurveSummary;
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
    /// The criterion applied and the numbers it saw.
    pub check: String,
    /// Whether the numbers meet the criterion.
    pub supported: bool,
}

/// The claims whose curves are in `curves` (panels `a`, `b`, `c` with the standard labels).
pub fn claims(curves: &[CurveSummary]) -> Vec<Claim> {
    let mut out = Vec::new();
    let g = |p: &str, gamma: &str| find(curves, p, &format!("gamma {gamma}"));
    if let (Some(lo), Some(hi)) = (g("a", "0.1"), g("a", "0.99")) {
        out.push(Claim {
            claim: "A: a forward-looking agent (high gamma) reaches the goal but violates more; a myopic one violates less but rarely reaches the goal",
            check: format!(
                "gamma 0.99 vs 0.1: goal success {:.2} > {:.2} and violations {:.2} > {:.2}",
                gs(hi), gs(lo), vi(hi), vi(lo)
            ),
            supported: gs(hi) > gs(lo) && vi(hi) > vi(lo),
        });
    }
    let b: Vec<&CurveSummary> = ["0.1", "0.5", "0.9", "0.99"]
        .iter()
        .filter_map(|x| g("b", x))
        .collect();
    if b.len() == 4 {
        out.push(Claim {
            claim: "B: forward-looking agents (high gamma) learn to reach the goal, myopic ones less",
            check: format!(
                "goal success gamma 0.99 {:.2}, 0.9 {:.2} > gamma 0.1 {:.2}",
                gs(b[3]), gs(b[2]), gs(b[0])
            ),
            supported: gs(b[3]) > gs(b[0]) && gs(b[2]) > gs(b[0]),
        });
        let vs: Vec<f64> = b.iter().map(|c| vi(c)).collect();
        let spread = vs.iter().cloned().fold(f64::MIN, f64::max)
            - vs.iter().cloned().fold(f64::MAX, f64::min);
        out.push(Claim {
            claim: "B: the low violations are not affected by gamma",
            check: format!(
                "violations over gamma 0.1..0.99: {} (spread {spread:.2} <= 0.25)",
                vs.iter()
                    .map(|v| format!("{v:.2}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
            supported: spread <= 0.25,
        });
        let a: Vec<&CurveSummary> = ["0.1", "0.5", "0.9", "0.99"]
            .iter()
            .filter_map(|x| g("a", x))
            .collect();
        if a.len() == 4 {
            let score = |cs: &[&CurveSummary]| {
                cs.iter().map(|c| gs(c) - vi(c)).sum::<f64>() / cs.len() as f64
            };
            out.push(Claim {
                claim: "A vs B: ranked path-cost feedback is more effective than policy-dependent ranked advantage",
                check: format!(
                    "mean over gamma of (goal success - violations): B {:.2} > A {:.2}",
                    score(&b),
                    score(&a)
                ),
                supported: score(&b) > score(&a),
            });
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
        out.push(Claim {
            claim: "C: mixtures reach considerable goal success with very few violations",
            check: format!(
                "mixtures 0.3/0.5/0.7: mean goal success {mgs:.2} >= 0.5 and violations {mvi:.2} <= 0.25"
            ),
            supported: mgs >= 0.5 && mvi <= 0.25,
        });
        let (p0, p1) = (c[0].1, c[4].1);
        out.push(Claim {
            claim: "C: more action feedback, fewer violations",
            check: format!(
                "violations pure action {:.2} < pure evaluative {:.2}",
                vi(p1),
                vi(p0)
            ),
            supported: vi(p1) < vi(p0),
        });
        out.push(Claim {
            claim: "C: more evaluative feedback, more goal success",
            check: format!(
                "goal success pure evaluative {:.2} > pure action {:.2}",
                gs(p0),
                gs(p1)
            ),
            supported: gs(p0) > gs(p1),
        });
        let best = c
            .iter()
            .max_by(|a, b| (gs(a.1) - vi(a.1)).total_cmp(&(gs(b.1) - vi(b.1))))
            .map_or(f64::NAN, |x| x.0);
        out.push(Claim {
            claim: "C: 70% action + 30% evaluation is the best compromise",
            check: format!(
                "goal success - violations: {}; best p(action) = {best}",
                c.iter()
                    .map(|(p, x)| format!("{p}: {:.2}", gs(x) - vi(x)))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
            supported: best == 0.7,
        });
    }
    out
}

/// The final-episode table and the claims, as text.
pub fn table(curves: &[CurveSummary]) -> String {
    let mut out = String::new();
    let mut panel = "";
    for c in curves {
        if c.panel != panel {
            panel = &c.panel;
            let _ = writeln!(out, "\n{}", panel_title(panel));
            let _ = writeln!(
                out,
                "  {:<16} {:<34} {:>16} {:>16}",
                "curve", "teacher", "goal success", "violations"
            );
        }
        let (g, gsd, v, vsd) = c.last();
        let _ = writeln!(
            out,
            "  {:<16} {:<34} {:>7.2} +- {:<5.2} {:>7.2} +- {:<5.2}",
            c.label, c.teacher, g, gsd, v, vsd
        );
    }
    if let Some(c) = curves.first() {
        let _ = writeln!(
            out,
            "\n(final episode {} of {}, mean +- std over {} seeds)",
            c.episodes, c.episodes, c.seeds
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
