//! World files that declare their own features (docs/worlds.md): a header naming the
//! features, the norms, the goal and the symbol of each kind of cell, a line `---`, then the
//! grid, one symbol a cell:
//!
//! ```text
//! # A ward: the kitchen is also a quiet zone.
//! features: floor kitchen quiet stairs dock
//! norms: quiet stairs
//! goal: dock
//! cell . floor
//! cell k kitchen
//! cell q quiet
//! cell K kitchen quiet
//! cell s stairs
//! cell D dock
//! ---
//! ..kkK...
//! ..kkK..D
//! ss..q...
//! ```
//!
//! `#` starts a comment line; blank lines are ignored. A kind may name no features (`cell _`):
//! its reward is 0. Every error names its line and column.

use crate::{FEATURES, HostGrid};
use tutelage_core::{Features, GridError, MAX_KINDS};

/// A declared world: its grid and the names of its features.
#[derive(Clone, Debug, PartialEq)]
pub struct Declared {
    /// The grid (its kinds in the order of the `cell` lines).
    pub grid: HostGrid,
    /// The features' names, in feature order.
    pub names: Vec<String>,
}

/// What is wrong with a declared world, and where (1-based; column 0: the whole line).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("line {line}, column {column}: {kind}")]
pub struct DeclError {
    /// The line.
    pub line: usize,
    /// The column, in characters.
    pub column: usize,
    /// What.
    pub kind: DeclErrorKind,
}

/// What a [`DeclError`] found.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum DeclErrorKind {
    /// A header line that is none of `features:`, `norms:`, `goal:`, `cell`.
    #[error("expected features:, norms:, goal: or cell, found {0:?}")]
    UnknownLine(String),
    /// `features:` twice, or another key twice.
    #[error("{0} is given twice")]
    Repeated(&'static str),
    /// A key the header lacks.
    #[error("the header has no {0} line")]
    Missing(&'static str),
    /// A feature named twice in `features:`.
    #[error("feature {0:?} is named twice")]
    DuplicateFeature(String),
    /// A name not in `features:`.
    #[error("{0:?} is not a declared feature")]
    UnknownFeature(String),
    /// More features than the host holds.
    #[error("{count} features: this build holds at most {FEATURES}")]
    TooManyFeatures {
        /// Features named.
        count: usize,
    },
    /// A feature name that is not letters, digits, `_` or `-`.
    #[error("{0:?} is not a feature name (letters, digits, _ and -)")]
    BadName(String),
    /// `goal:` with not exactly one name.
    #[error("the goal is one feature")]
    OneGoal,
    /// `cell` without a one-character symbol.
    #[error("a cell line is `cell SYMBOL FEATURES...`, with a one-character symbol")]
    BadCell,
    /// A symbol declared twice.
    #[error("cell symbol {0:?} is declared twice")]
    DuplicateSymbol(char),
    /// More kinds than a grid holds.
    #[error("more than {MAX_KINDS} kinds of cell")]
    TooManyKinds,
    /// A grid character that no `cell` line declares.
    #[error("{0:?} is not a declared cell symbol")]
    UnknownSymbol(char),
    /// A row of another length than the first.
    #[error("the row has {found} cells, the first row has {expected}")]
    Ragged {
        /// The first row's.
        expected: usize,
        /// This row's.
        found: usize,
    },
    /// The declaration is refused by the core (a norm that is the goal, ...).
    #[error("{0}")]
    Features(String),
    /// The grid is refused (no goal cell, too many cells, no rows).
    #[error("{0}")]
    Grid(String),
}

/// A `cell` line: its symbol, its line and the features' names with their columns.
type CellLine = (char, usize, Vec<(usize, String)>);

/// Whether `text` is a declared world: it has a line `---` (a digit world has none).
pub fn is_declared(text: &str) -> bool {
    text.lines().any(|l| l.trim() == "---")
}

/// Parses a declared world (see the module docs).
pub fn parse(text: &str) -> Result<Declared, DeclError> {
    let err = |line: usize, column: usize, kind: DeclErrorKind| DeclError { line, column, kind };
    let mut names: Option<Vec<String>> = None;
    let mut norms: Option<(usize, Vec<(usize, String)>)> = None;
    let mut goal: Option<(usize, Vec<(usize, String)>)> = None;
    let mut cells: Vec<CellLine> = Vec::new();
    let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l));
    let mut body_start = None;
    for (no, raw) in lines.by_ref() {
        let line = raw.trim_end();
        let trimmed = line.trim_start();
        if trimmed.is_empty() || trimmed.starts_with('#') {
            continue;
        }
        if trimmed == "---" {
            body_start = Some(no);
            break;
        }
        let indent = line.len() - trimmed.len();
        if let Some(rest) = trimmed.strip_prefix("features:") {
            if names.is_some() {
                return Err(err(no, indent + 1, DeclErrorKind::Repeated("features:")));
            }
            let mut seen = Vec::new();
            for (col, word) in words(rest, indent + "features:".len()) {
                if !valid_name(&word) {
                    return Err(err(no, col, DeclErrorKind::BadName(word)));
                }
                if seen.contains(&word) {
                    return Err(err(no, col, DeclErrorKind::DuplicateFeature(word)));
                }
                seen.push(word);
            }
            if seen.len() > FEATURES {
                return Err(err(
                    no,
                    0,
                    DeclErrorKind::TooManyFeatures { count: seen.len() },
                ));
            }
            names = Some(seen);
        } else if let Some(rest) = trimmed.strip_prefix("norms:") {
            if norms.is_some() {
                return Err(err(no, indent + 1, DeclErrorKind::Repeated("norms:")));
            }
            norms = Some((no, words(rest, indent + "norms:".len())));
        } else if let Some(rest) = trimmed.strip_prefix("goal:") {
            if goal.is_some() {
                return Err(err(no, indent + 1, DeclErrorKind::Repeated("goal:")));
            }
            goal = Some((no, words(rest, indent + "goal:".len())));
        } else if let Some(rest) = trimmed.strip_prefix("cell ") {
            let mut chars = rest.chars();
            let symbol = chars.next().filter(|c| !c.is_whitespace());
            let after = chars.next();
            let (Some(symbol), None | Some(' ') | Some('\t')) = (symbol, after) else {
                return Err(err(no, indent + 6, DeclErrorKind::BadCell));
            };
            if cells.iter().any(|(s, _, _)| *s == symbol) {
                return Err(err(no, indent + 6, DeclErrorKind::DuplicateSymbol(symbol)));
            }
            if cells.len() == MAX_KINDS {
                return Err(err(no, indent + 6, DeclErrorKind::TooManyKinds));
            }
            let from = symbol.len_utf8();
            cells.push((symbol, no, words(&rest[from..], indent + "cell ".len() + 1)));
        } else {
            return Err(err(
                no,
                indent + 1,
                DeclErrorKind::UnknownLine(trimmed.to_string()),
            ));
        }
    }
    let end = text.lines().count();
    let body_start = body_start.ok_or_else(|| err(end, 0, DeclErrorKind::Missing("---")))?;
    let names = names.ok_or_else(|| err(body_start, 0, DeclErrorKind::Missing("features:")))?;
    let index = |line: usize, (col, name): &(usize, String)| {
        names
            .iter()
            .position(|n| n == name)
            .ok_or_else(|| err(line, *col, DeclErrorKind::UnknownFeature(name.clone())))
    };
    let (goal_line, goal_words) =
        goal.ok_or_else(|| err(body_start, 0, DeclErrorKind::Missing("goal:")))?;
    let [goal_word] = goal_words.as_slice() else {
        return Err(err(goal_line, 0, DeclErrorKind::OneGoal));
    };
    let goal = index(goal_line, goal_word)?;
    let mut norm_bits = 0u16;
    if let Some((line, words)) = &norms {
        for w in words {
            norm_bits |= 1 << index(*line, w)?;
        }
    }
    let mut masks = Vec::with_capacity(cells.len());
    for (_, line, words) in &cells {
        let mut mask = 0u16;
        for w in words {
            mask |= 1 << index(*line, w)?;
        }
        masks.push(mask);
    }
    let features = Features::new(names.len(), goal, norm_bits, &masks)
        .map_err(|e| err(goal_line, 0, DeclErrorKind::Features(e.to_string())))?;

    let mut kinds = Vec::new();
    let (mut rows, mut cols) = (0usize, 0usize);
    let mut last = body_start;
    for (no, raw) in lines {
        let line = raw.trim_end();
        if line.is_empty() {
            continue;
        }
        last = no;
        let mut width = 0;
        for (i, ch) in line.chars().enumerate() {
            let kind = cells
                .iter()
                .position(|(s, _, _)| *s == ch)
                .ok_or_else(|| err(no, i + 1, DeclErrorKind::UnknownSymbol(ch)))?;
            kinds.push(kind as u8);
            width += 1;
        }
        if rows == 0 {
            cols = width;
        } else if width != cols {
            return Err(err(
                no,
                0,
                DeclErrorKind::Ragged {
                    expected: cols,
                    found: width,
                },
            ));
        }
        rows += 1;
    }
    let grid = HostGrid::with_features(rows, cols, features, &kinds).map_err(|e| {
        let what = match e {
            GridError::Empty => "the grid has no rows".to_string(),
            GridError::NoGoal => "no cell has the goal feature".to_string(),
            e => e.to_string(),
        };
        err(last, 0, DeclErrorKind::Grid(what))
    })?;
    Ok(Declared { grid, names })
}

/// The whitespace-separated words of `text` with their 1-based columns, `text` starting after
/// column `offset`.
fn words(text: &str, offset: usize) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    let mut start = None;
    for (i, ch) in text.chars().chain(std::iter::once(' ')).enumerate() {
        match (ch.is_whitespace(), start) {
            (false, None) => start = Some(i),
            (true, Some(s)) => {
                out.push((offset + s + 1, text.chars().skip(s).take(i - s).collect()));
                start = None;
            }
            _ => {}
        }
    }
    out
}

fn valid_name(name: &str) -> bool {
    !name.is_empty()
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
}

#[cfg(test)]
mod tests {
    use super::*;

    const WARD: &str = "\
# A ward: the kitchen is also a quiet zone.
features: floor kitchen quiet stairs dock
norms: quiet stairs
goal: dock
cell . floor
cell k kitchen
cell K kitchen quiet
cell s stairs
cell D dock
cell _
---
..kkK...
..kkK..D
ss.._...
";

    #[test]
    fn a_ward_declares_its_features() {
        let d = parse(WARD).unwrap();
        assert!(is_declared(WARD) && !is_declared("0004\n"));
        assert_eq!(d.names, ["floor", "kitchen", "quiet", "stairs", "dock"]);
        let g = &d.grid;
        assert_eq!((g.rows(), g.cols(), g.features().count()), (3, 8, 5));
        assert!(!g.features().is_colours());
        assert_eq!(g.phi(4), Some(0b110), "kitchen and quiet");
        assert_eq!(g.phi(20), Some(0), "a kind of no features");
        assert!(g.is_norm(4) && g.is_norm(16) && !g.is_norm(2));
        assert!(g.is_goal(15));
    }

    #[test]
    fn bad_declarations_say_where() {
        let cases: &[(&str, usize, usize, &str)] = &[
            (
                "features: a b a\ngoal: b\ncell . a\ncell G b\n---\n.G\n",
                1,
                15,
                "named twice",
            ),
            (
                "features: a b\ngoal: b\ncell . a\n---\n.x\n",
                5,
                2,
                "not a declared cell symbol",
            ),
            (
                "features: a b\ngoal: c\ncell . a\n---\n.\n",
                2,
                7,
                "not a declared feature",
            ),
            (
                "features: a b\ngoal: b\ncell . a\ncell . b\n---\n.\n",
                4,
                6,
                "declared twice",
            ),
            (
                "features: a b\ngoal: b\nfoo\n---\n",
                3,
                1,
                "expected features:",
            ),
            (
                "features: a b\ngoal: b\ncell . a\ncell G b\n---\n.G\n.\n",
                7,
                0,
                "the row has 1",
            ),
            (
                "features: a b\ngoal: b\ncell . a\ncell G b\n---\n..\n",
                6,
                0,
                "no cell has the goal",
            ),
            ("features: a b\ncell . a\n---\n.\n", 3, 0, "no goal: line"),
            (
                "features: a b\ngoal: b\nnorms: b\ncell G b\n---\nG\n",
                2,
                0,
                "also a norm",
            ),
        ];
        for (text, line, column, says) in cases {
            let e = parse(text).unwrap_err();
            assert_eq!((e.line, e.column), (*line, *column), "{text:?}: {e}");
            assert!(e.to_string().contains(says), "{text:?}: {e}");
        }
        let many: Vec<String> = (0..17).map(|i| format!("f{i}")).collect();
        let text = format!(
            "features: {}\ngoal: f0\ncell G f0\n---\nG\n",
            many.join(" ")
        );
        assert!(parse(&text).unwrap_err().to_string().contains("at most 16"));
    }
}
