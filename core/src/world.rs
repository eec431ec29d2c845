//! The grid world: cell colours (the reward features), actions, and moves clipped at the border.
//!
//! States are numbered row-major, `s = r * cols + c`, with row 0 at the top. A [`Grid`] holds up
//! to `N` cells; its `rows x cols` are checked against `N` when it is built, so every state index
//! below [`Grid::len`] is valid and every move stays on the grid.

use core::fmt;

/// Number of reward features: one per [`Colour`].
pub const NUM_FEATURES: usize = 5;
/// Number of actions: one per [`Action`].
pub const NUM_ACTIONS: usize = 5;

/// The colour of a cell. It is the cell's only reward feature: `phi(s)` is the one-hot vector of
/// its colour, so `R(s) = w[colour(s) as usize]`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[repr(u8)]
pub enum Colour {
    /// Free floor.
    White = 0,
    /// A prohibited room.
    Blue = 1,
    /// A prohibited room.
    Orange = 2,
    /// A prohibited room.
    Yellow = 3,
    /// The goal.
    Green = 4,
}

impl Colour {
    /// All colours in feature order.
    pub const ALL: [Colour; NUM_FEATURES] = [
        Colour::White,
        Colour::Blue,
        Colour::Orange,
        Colour::Yellow,
        Colour::Green,
    ];

    /// The feature index `0..5` of this colour.
    #[inline]
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The colour with feature index `i`, or `None` if `i >= 5`.
    pub const fn from_index(i: usize) -> Option<Colour> {
        match i {
            0 => Some(Colour::White),
            1 => Some(Colour::Blue),
            2 => Some(Colour::Orange),
            3 => Some(Colour::Yellow),
            4 => Some(Colour::Green),
            _ => None,
        }
    }

    /// Whether entering a cell of this colour breaks the norm (blue, orange, yellow).
    #[inline]
    pub const fn is_prohibited(self) -> bool {
        matches!(self, Colour::Blue | Colour::Orange | Colour::Yellow)
    }

    /// Whether this is the goal colour.
    #[inline]
    pub const fn is_goal(self) -> bool {
        matches!(self, Colour::Green)
    }
}

/// An action of the agent. Moves that would leave the grid leave the agent where it is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[repr(u8)]
pub enum Action {
    /// Row - 1.
    Up = 0,
    /// Column + 1.
    Right = 1,
    /// Row + 1.
    Down = 2,
    /// Column - 1.
    Left = 3,
    /// Stay in place.
    Stay = 4,
}

impl Action {
    /// All actions in index order (the order ties are broken in: lowest index first).
    pub const ALL: [Action; NUM_ACTIONS] = [
        Action::Up,
        Action::Right,
        Action::Down,
        Action::Left,
        Action::Stay,
    ];

    /// The index `0..5` of this action.
    #[inline]
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The action with index `i`, or `None` if `i >= 5`.
    pub const fn from_index(i: usize) -> Option<Action> {
        match i {
            0 => Some(Action::Up),
            1 => Some(Action::Right),
            2 => Some(Action::Down),
            3 => Some(Action::Left),
            4 => Some(Action::Stay),
            _ => None,
        }
    }

    /// The `(row, column)` displacement of this action.
    pub const fn delta(self) -> (i8, i8) {
        match self {
            Action::Up => (-1, 0),
            Action::Right => (0, 1),
            Action::Down => (1, 0),
            Action::Left => (0, -1),
            Action::Stay => (0, 0),
        }
    }

    /// The arrow used to draw this action in a policy map: `^ > v < x`.
    pub const fn arrow(self) -> char {
        match self {
            Action::Up => '^',
            Action::Right => '>',
            Action::Down => 'v',
            Action::Left => '<',
            Action::Stay => 'x',
        }
    }
}

/// Why a grid could not be built.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GridError {
    /// `rows` or `cols` is zero.
    Empty,
    /// `rows * cols` exceeds the capacity `N` (or `u16::MAX`).
    TooLarge {
        /// Cells asked for.
        cells: usize,
        /// Cells the grid type can hold.
        capacity: usize,
    },
    /// The number of colours given is not `rows * cols`.
    WrongCellCount {
        /// `rows * cols`.
        expected: usize,
        /// Colours given.
        found: usize,
    },
    /// No cell has the goal colour, so no episode could ever succeed.
    NoGoal,
}

impl fmt::Display for GridError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            GridError::Empty => write!(f, "the grid has no cells"),
            GridError::TooLarge { cells, capacity } => {
                write!(f, "{cells} cells exceed the capacity of {capacity}")
            }
            GridError::WrongCellCount { expected, found } => {
                write!(f, "expected {expected} cells, found {found}")
            }
            GridError::NoGoal => write!(f, "no cell has the goal colour 4"),
        }
    }
}

impl core::error::Error for GridError {}

/// What was wrong at a position of a grid text.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ParseErrorKind {
    /// A character that is not a colour digit `0`-`4`.
    BadDigit(char),
    /// A row whose length differs from the first row's.
    Ragged {
        /// Length of the first row.
        expected: usize,
        /// Length of this row.
        found: usize,
    },
    /// The text holds no rows.
    Empty,
    /// More cells (or a longer row, or more rows) than the grid type can hold.
    TooLarge {
        /// Cells the grid type can hold.
        capacity: usize,
    },
    /// No cell has the goal colour.
    NoGoal,
}

/// A grid text could not be parsed. `line` and `column` are 1-based; both are 0 where the error
/// concerns the whole text (empty, no goal).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ParseError {
    /// 1-based line of the offending character or row.
    pub line: usize,
    /// 1-based column (in characters) of the offending character.
    pub column: usize,
    /// What was wrong.
    pub kind: ParseErrorKind,
}

impl fmt::Display for ParseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.kind {
            ParseErrorKind::BadDigit(c) => write!(
                f,
                "line {}, column {}: {:?} is not a colour digit 0-4",
                self.line, self.column, c
            ),
            ParseErrorKind::Ragged { expected, found } => write!(
                f,
                "line {}: row has {} cells, the first row has {}",
                self.line, found, expected
            ),
            ParseErrorKind::Empty => write!(f, "the grid text has no rows"),
            ParseErrorKind::TooLarge { capacity } => write!(
                f,
                "line {}, column {}: the grid exceeds the capacity of {} cells",
                self.line, self.column, capacity
            ),
            ParseErrorKind::NoGoal => write!(f, "no cell has the goal colour 4"),
        }
    }
}

impl core::error::Error for ParseError {}

/// The world of the paper (reference world 1), 5 x 10.
pub const WORLD_1: &str = "\
0011000224
0011000000
0000000000
0033333300
0000333300";

/// Reference world 2, 5 x 10.
pub const WORLD_2: &str = "\
4333302200
0333302200
0011002200
0011002200
0000000000";

/// Reference world 3, 5 x 10.
pub const WORLD_3: &str = "\
0000000000
0022033000
0022433000
0022111000
0000111000";

/// The reference worlds, indexed by `number - 1`.
pub const BUILTIN_WORLDS: [&str; 3] = [WORLD_1, WORLD_2, WORLD_3];

/// A rectangular grid of at most `N` coloured cells.
///
/// Invariants (checked by every constructor): `1 <= rows`, `1 <= cols`, `rows * cols <= N`,
/// `rows * cols <= u16::MAX`, and at least one cell is green.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Grid<const N: usize> {
    rows: u16,
    cols: u16,
    cells: [Colour; N],
}

impl<const N: usize> Grid<N> {
    /// Builds a grid from `rows * cols` colours given row-major.
    pub fn new(rows: usize, cols: usize, colours: &[Colour]) -> Result<Self, GridError> {
        if rows == 0 || cols == 0 {
            return Err(GridError::Empty);
        }
        let cells = rows.saturating_mul(cols);
        let capacity = N.min(u16::MAX as usize);
        if cells > capacity {
            return Err(GridError::TooLarge { cells, capacity });
        }
        if colours.len() != cells {
            return Err(GridError::WrongCellCount {
                expected: cells,
                found: colours.len(),
            });
        }
        if !colours.iter().any(|c| c.is_goal()) {
            return Err(GridError::NoGoal);
        }
        let mut grid = Grid {
            rows: rows as u16,
            cols: cols as u16,
            cells: [Colour::White; N],
        };
        for (c, &colour) in grid.cells.iter_mut().zip(colours) {
            *c = colour;
        }
        Ok(grid)
    }

    /// A grid of no cells, all of whose bytes are zero, which breaks the invariants above: only
    /// for [`crate::session::StaticSession`], which holds it until it is booted with a real
    /// world and never lets it be seen.
    pub(crate) const fn zeroed() -> Self {
        Grid {
            rows: 0,
            cols: 0,
            cells: [Colour::White; N],
        }
    }

    /// Parses a grid from text: one row per line, one digit `0`-`4` per cell (see [`Colour`]).
    ///
    /// Leading and trailing blank lines and trailing whitespace on a line are ignored, as is a
    /// final newline; any other character is an error with its line and column.
    pub fn parse(text: &str) -> Result<Self, ParseError> {
        let capacity = N.min(u16::MAX as usize);
        let mut grid = Grid {
            rows: 0,
            cols: 0,
            cells: [Colour::White; N],
        };
        let mut rows = 0usize;
        let mut cols = 0usize;
        let mut cells = 0usize;
        let mut has_goal = false;
        // Lines after the last non-blank one are trailing blanks; blank lines inside are ragged.
        let mut pending_blank: Option<usize> = None;
        for (line_index, raw) in text.lines().enumerate() {
            let line_no = line_index + 1;
            let line = raw.trim_end();
            if line.is_empty() {
                if rows > 0 && pending_blank.is_none() {
                    pending_blank = Some(line_no);
                }
                continue;
            }
            if let Some(blank) = pending_blank {
                return Err(ParseError {
                    line: blank,
                    column: 0,
                    kind: ParseErrorKind::Ragged {
                        expected: cols,
                        found: 0,
                    },
                });
            }
            let mut width = 0usize;
            for (col_index, ch) in line.chars().enumerate() {
                let colour = ch
                    .to_digit(10)
                    .and_then(|d| Colour::from_index(d as usize))
                    .ok_or(ParseError {
                        line: line_no,
                        column: col_index + 1,
                        kind: ParseErrorKind::BadDigit(ch),
                    })?;
                if cells >= capacity {
                    return Err(ParseError {
                        line: line_no,
                        column: col_index + 1,
                        kind: ParseErrorKind::TooLarge { capacity },
                    });
                }
                grid.cells[cells] = colour;
                has_goal |= colour.is_goal();
                cells += 1;
                width += 1;
            }
            if rows == 0 {
                cols = width;
            } else if width != cols {
                return Err(ParseError {
                    line: line_no,
                    column: 0,
                    kind: ParseErrorKind::Ragged {
                        expected: cols,
                        found: width,
                    },
                });
            }
            rows += 1;
        }
        if rows == 0 {
            return Err(ParseError {
                line: 0,
                column: 0,
                kind: ParseErrorKind::Empty,
            });
        }
        if !has_goal {
            return Err(ParseError {
                line: 0,
                column: 0,
                kind: ParseErrorKind::NoGoal,
            });
        }
        grid.rows = rows as u16;
        grid.cols = cols as u16;
        Ok(grid)
    }

    /// Reference world `number` (1, 2 or 3; see [`BUILTIN_WORLDS`]), or `None` for another
    /// number or if `N < 50`.
    pub fn builtin(number: usize) -> Option<Self> {
        let text = BUILTIN_WORLDS.get(number.checked_sub(1)?)?;
        Self::parse(text).ok()
    }

    /// Number of rows.
    #[inline]
    pub const fn rows(&self) -> usize {
        self.rows as usize
    }

    /// Number of columns.
    #[inline]
    pub const fn cols(&self) -> usize {
        self.cols as usize
    }

    /// Number of cells (states), `rows * cols`.
    #[inline]
    pub const fn len(&self) -> usize {
        self.rows as usize * self.cols as usize
    }

    /// Always false: a grid has at least one cell.
    #[inline]
    pub const fn is_empty(&self) -> bool {
        false
    }

    /// The colours of the cells, row-major, `len()` of them.
    #[inline]
    pub fn cells(&self) -> &[Colour] {
        // `len() <= N` always holds; `get` keeps the panic path out of firmware builds.
        self.cells.get(..self.len()).unwrap_or(&self.cells)
    }

    /// The colour of state `s`, or `None` if `s >= len()`.
    #[inline]
    pub fn colour(&self, s: usize) -> Option<Colour> {
        self.cells().get(s).copied()
    }

    /// The state of cell `(row, col)`, or `None` if it is off the grid.
    #[inline]
    pub fn state(&self, row: usize, col: usize) -> Option<usize> {
        (row < self.rows() && col < self.cols()).then(|| row * self.cols() + col)
    }

    /// The `(row, col)` of state `s` (`s` must be below `len()` for a meaningful answer).
    #[inline]
    pub const fn position(&self, s: usize) -> (usize, usize) {
        (s / self.cols as usize, s % self.cols as usize)
    }

    /// The state reached from `s` by `a`: a move off the grid leaves the agent at `s`.
    ///
    /// For `s >= len()` the answer is `s` itself; callers validate states first.
    #[inline]
    pub fn next(&self, s: usize, a: Action) -> usize {
        step(self.rows(), self.cols(), s, a)
    }

    /// Whether `a` at `s` would bump into the border (a move that the border turns into staying).
    /// `Stay` never bumps.
    #[inline]
    pub fn bumps(&self, s: usize, a: Action) -> bool {
        a != Action::Stay && self.next(s, a) == s
    }

    /// Iterator over the states whose colour is `colour`.
    pub fn states_of(&self, colour: Colour) -> impl Iterator<Item = usize> + '_ {
        self.cells()
            .iter()
            .enumerate()
            .filter(move |(_, c)| **c == colour)
            .map(|(s, _)| s)
    }
}

/// The state reached from `s` by `a` on a `rows x cols` grid, clipped at the border. A state
/// outside the grid (or a grid with no columns) stays where it is.
#[inline(always)]
pub(crate) fn step(rows: usize, cols: usize, s: usize, a: Action) -> usize {
    if cols == 0 || s >= rows * cols {
        return s;
    }
    let (r, c) = (s / cols, s % cols);
    match a {
        Action::Up if r > 0 => s - cols,
        Action::Right if c + 1 < cols => s + 1,
        Action::Down if r + 1 < rows => s + cols,
        Action::Left if c > 0 => s - 1,
        _ => s,
    }
}

impl<const N: usize> fmt::Display for Grid<N> {
    /// Writes the grid in the text form [`Grid::parse`] reads.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for r in 0..self.rows() {
            if r > 0 {
                writeln!(f)?;
            }
            for c in 0..self.cols() {
                write!(f, "{}", self.cells[r * self.cols() + c].index())?;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    type G = Grid<64>;

    #[test]
    fn builtin_worlds_parse() {
        for n in 1..=3 {
            let g = G::builtin(n).unwrap();
            assert_eq!((g.rows(), g.cols()), (5, 10));
            assert!(g.states_of(Colour::Green).count() > 0);
        }
        assert!(G::builtin(0).is_none());
        assert!(G::builtin(4).is_none());
        assert!(Grid::<49>::builtin(1).is_none());
    }

    #[test]
    fn world_1_colours() {
        let g = G::builtin(1).unwrap();
        assert_eq!(g.colour(2), Some(Colour::Blue));
        assert_eq!(g.colour(7), Some(Colour::Orange));
        assert_eq!(g.colour(9), Some(Colour::Green));
        assert_eq!(g.colour(g.state(4, 5).unwrap()), Some(Colour::Yellow));
        assert_eq!(g.colour(50), None);
    }

    #[test]
    fn moves_are_clipped() {
        let g = G::builtin(1).unwrap();
        assert_eq!(g.next(0, Action::Up), 0);
        assert_eq!(g.next(0, Action::Left), 0);
        assert_eq!(g.next(0, Action::Right), 1);
        assert_eq!(g.next(0, Action::Down), 10);
        assert_eq!(g.next(9, Action::Right), 9);
        assert_eq!(g.next(49, Action::Down), 49);
        assert_eq!(g.next(15, Action::Stay), 15);
        assert!(g.bumps(0, Action::Up));
        assert!(!g.bumps(0, Action::Stay));
        assert!(!g.bumps(15, Action::Up));
    }

    #[test]
    fn display_round_trips() {
        let g = G::builtin(2).unwrap();
        let mut buf = [0u8; 64];
        let mut w = Buf(&mut buf, 0);
        use core::fmt::Write;
        write!(w, "{g}").unwrap();
        let n = w.1;
        let text = core::str::from_utf8(&buf[..n]).unwrap();
        assert_eq!(text, WORLD_2);
    }

    struct Buf<'a>(&'a mut [u8], usize);
    impl core::fmt::Write for Buf<'_> {
        fn write_str(&mut self, s: &str) -> core::fmt::Result {
            let end = self.1 + s.len();
            self.0
                .get_mut(self.1..end)
                .ok_or(core::fmt::Error)?
                .copy_from_slice(s.as_bytes());
            self.1 = end;
            Ok(())
        }
    }

    #[test]
    fn parse_errors_are_precise() {
        let e = G::parse("0104\n0150\n").unwrap_err();
        assert_eq!(
            e,
            ParseError {
                line: 2,
                column: 3,
                kind: ParseErrorKind::BadDigit('5')
            }
        );
        let e = G::parse("0104\n010\n").unwrap_err();
        assert_eq!(e.line, 2);
        assert_eq!(
            e.kind,
            ParseErrorKind::Ragged {
                expected: 4,
                found: 3
            }
        );
        assert_eq!(G::parse("").unwrap_err().kind, ParseErrorKind::Empty);
        assert_eq!(G::parse("\n  \n").unwrap_err().kind, ParseErrorKind::Empty);
        assert_eq!(
            G::parse("0000\n0110").unwrap_err().kind,
            ParseErrorKind::NoGoal
        );
        let e = Grid::<4>::parse("004\n000").unwrap_err();
        assert_eq!(
            (e.line, e.column, e.kind),
            (2, 2, ParseErrorKind::TooLarge { capacity: 4 })
        );
        let e = G::parse("04\n\n00").unwrap_err();
        assert_eq!(e.line, 2);
        assert!(matches!(e.kind, ParseErrorKind::Ragged { .. }));
        // Trailing blank lines and whitespace are fine.
        let g = G::parse("\n04 \n00\n\n").unwrap();
        assert_eq!((g.rows(), g.cols()), (2, 2));
    }

    #[test]
    fn new_checks_sizes() {
        use Colour::*;
        assert_eq!(G::new(0, 3, &[]), Err(GridError::Empty));
        assert_eq!(
            Grid::<3>::new(2, 2, &[White, White, White, Green]),
            Err(GridError::TooLarge {
                cells: 4,
                capacity: 3
            })
        );
        assert_eq!(
            G::new(1, 2, &[Green]),
            Err(GridError::WrongCellCount {
                expected: 2,
                found: 1
            })
        );
        assert_eq!(G::new(1, 2, &[White, Blue]), Err(GridError::NoGoal));
        let g = G::new(1, 2, &[White, Green]).unwrap();
        assert_eq!(g.len(), 2);
        assert_eq!(
            G::new(usize::MAX, 2, &[]).unwrap_err(),
            GridError::TooLarge {
                cells: usize::MAX,
                capacity: 64
            }
        );
    }
}
