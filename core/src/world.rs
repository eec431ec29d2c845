//! The grid world: cell colours (the reward features), actions, and moves clipped at the border.
//!
//! States are numbered row-major, `s = r * cols + c`, with row 0 at the top. A [`Grid`] holds up
//! to `N` cells; its `rows x cols` are checked against `N` when it is built, so every state index
//! below [`Grid::len`] is valid and every move stays on the grid.

use core::fmt;

/// Number of reward features of a colour world (one per [`Colour`]): the feature count `F` a
/// grid, learner, session or snapshot has unless its type says otherwise.
pub const NUM_FEATURES: usize = 5;
/// Most reward features a grid can declare: a cell kind's features are a 16-bit set.
pub const MAX_FEATURES: usize = 16;
/// Most kinds of cell a grid can declare (a colour world has five).
pub const MAX_KINDS: usize = 16;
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

/// What a grid's reward features are: how many (`count`), which one is the goal, which ones are
/// norms (entering a cell with a norm feature is a violation), and the features of each kind of
/// cell. The reward of a cell of kind `k` is `R(s) = w . phi(s)`, the sum of the weights of
/// the features in `mask(k)` (in increasing feature order; one feature: exactly its weight).
///
/// A colour world ([`Features::COLOURS`]) has five features, one per [`Colour`], and five
/// kinds, kind `k` having feature `k` alone (one-hot); a declared world may give a kind several
/// features (multi-hot: a kitchen that is also a quiet zone) or none (its reward is 0).
///
/// Invariants (checked by [`Features::new`]): `1 <= count <= MAX_FEATURES`, `goal < count`,
/// the goal is not a norm, every norm and every kind's feature is below `count`, and
/// `1 <= kinds <= MAX_KINDS`.
///
/// Declared worlds need the crate feature `declared-worlds`: it keeps the declaration (38
/// bytes) in every grid. Without it a grid holds colour worlds only, `Features` has no bytes
/// and its queries are constants, so a firmware of colour worlds pays nothing for them
/// ([`Features::new`] then refuses any other declaration).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Features {
    #[cfg(feature = "declared-worlds")]
    table: Table,
}

/// The bytes of a declaration.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
struct Table {
    count: u8,
    goal: u8,
    kinds: u8,
    norms: u16,
    masks: [u16; MAX_KINDS],
}

/// The colour world's declaration.
const COLOUR_TABLE: Table = Table {
    count: NUM_FEATURES as u8,
    goal: Colour::Green as u8,
    kinds: NUM_FEATURES as u8,
    norms: (1 << Colour::Blue as u16) | (1 << Colour::Orange as u16) | (1 << Colour::Yellow as u16),
    masks: [1, 2, 4, 8, 16, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0],
};

impl Features {
    /// The paper's colour world: features white, blue, orange, yellow, green; green the goal;
    /// blue, orange and yellow norms; kind `k` is colour `k`, one-hot.
    pub const COLOURS: Features = Features {
        #[cfg(feature = "declared-worlds")]
        table: COLOUR_TABLE,
    };

    /// All zeros: not valid (only inside a grid that is not yet built, see [`Grid::zeroed`]).
    const ZEROED: Features = Features {
        #[cfg(feature = "declared-worlds")]
        table: Table {
            count: 0,
            goal: 0,
            kinds: 0,
            norms: 0,
            masks: [0; MAX_KINDS],
        },
    };

    #[inline(always)]
    const fn table(&self) -> &Table {
        #[cfg(feature = "declared-worlds")]
        {
            &self.table
        }
        #[cfg(not(feature = "declared-worlds"))]
        {
            &COLOUR_TABLE
        }
    }

    /// Checks and builds a declaration: `count` features, feature `goal` the goal, the
    /// features in the bit set `norms` norms, and kind `k` with the features in the bit set
    /// `masks[k]` (bit `f` for feature `f`).
    pub fn new(
        count: usize,
        goal: usize,
        norms: u16,
        masks: &[u16],
    ) -> Result<Self, FeaturesError> {
        if count == 0 || count > MAX_FEATURES {
            return Err(FeaturesError::Count { count });
        }
        if goal >= count {
            return Err(FeaturesError::Goal { goal, count });
        }
        let all = if count == MAX_FEATURES {
            u16::MAX
        } else {
            (1u16 << count) - 1
        };
        if norms & !all != 0 {
            return Err(FeaturesError::Feature {
                feature: (norms & !all).trailing_zeros() as usize,
                count,
            });
        }
        if norms & (1 << goal) != 0 {
            return Err(FeaturesError::GoalIsNorm);
        }
        if masks.is_empty() || masks.len() > MAX_KINDS {
            return Err(FeaturesError::Kinds { kinds: masks.len() });
        }
        let mut table = [0u16; MAX_KINDS];
        for (slot, &mask) in table.iter_mut().zip(masks) {
            if mask & !all != 0 {
                return Err(FeaturesError::Feature {
                    feature: (mask & !all).trailing_zeros() as usize,
                    count,
                });
            }
            *slot = mask;
        }
        let table = Table {
            count: count as u8,
            goal: goal as u8,
            kinds: masks.len() as u8,
            norms,
            masks: table,
        };
        #[cfg(feature = "declared-worlds")]
        {
            Ok(Features { table })
        }
        #[cfg(not(feature = "declared-worlds"))]
        {
            if table == COLOUR_TABLE {
                Ok(Features::COLOURS)
            } else {
                Err(FeaturesError::NotBuilt)
            }
        }
    }

    /// The number of features.
    #[inline]
    pub const fn count(&self) -> usize {
        self.table().count as usize
    }

    /// The goal feature.
    #[inline]
    pub const fn goal(&self) -> usize {
        self.table().goal as usize
    }

    /// The norm features, bit `f` for feature `f`.
    #[inline]
    pub const fn norms(&self) -> u16 {
        self.table().norms
    }

    /// Whether feature `f` is a norm.
    #[inline]
    pub const fn is_norm(&self, f: usize) -> bool {
        f < 16 && self.norms() & (1 << f) != 0
    }

    /// The number of kinds of cell.
    #[inline]
    pub const fn kinds(&self) -> usize {
        self.table().kinds as usize
    }

    /// The features of kind `k` (bit `f` for feature `f`), or `None` if there is no kind `k`.
    #[inline]
    pub fn mask(&self, k: usize) -> Option<u16> {
        self.masks().get(k).copied()
    }

    /// The features of every kind, `kinds()` of them.
    #[inline]
    pub fn masks(&self) -> &[u16] {
        let table = self.table();
        table.masks.get(..self.kinds()).unwrap_or(&table.masks)
    }

    /// Whether this is the colour world's declaration, [`Features::COLOURS`].
    #[inline]
    pub fn is_colours(&self) -> bool {
        *self.table() == COLOUR_TABLE
    }
}

/// A feature declaration out of range (see [`Features::new`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FeaturesError {
    /// No features, or more than [`MAX_FEATURES`].
    Count {
        /// Features declared.
        count: usize,
    },
    /// The goal is not one of the features.
    Goal {
        /// The goal feature given.
        goal: usize,
        /// Features declared.
        count: usize,
    },
    /// The goal feature is also a norm.
    GoalIsNorm,
    /// A norm or a kind names a feature that is not declared.
    Feature {
        /// The first such feature.
        feature: usize,
        /// Features declared.
        count: usize,
    },
    /// No kinds of cell, or more than [`MAX_KINDS`].
    Kinds {
        /// Kinds declared.
        kinds: usize,
    },
    /// A declaration other than the colours' in a build without the crate feature
    /// `declared-worlds`.
    NotBuilt,
}

impl fmt::Display for FeaturesError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            FeaturesError::Count { count } => {
                write!(f, "{count} features: a world has 1 to {MAX_FEATURES}")
            }
            FeaturesError::Goal { goal, count } => {
                write!(
                    f,
                    "the goal is feature {goal}, but there are {count} features"
                )
            }
            FeaturesError::GoalIsNorm => write!(f, "the goal feature is also a norm"),
            FeaturesError::Feature { feature, count } => {
                write!(
                    f,
                    "feature {feature} is named, but there are {count} features"
                )
            }
            FeaturesError::Kinds { kinds } => {
                write!(f, "{kinds} kinds of cell: a world has 1 to {MAX_KINDS}")
            }
            FeaturesError::NotBuilt => {
                write!(
                    f,
                    "this build holds colour worlds only (no declared features)"
                )
            }
        }
    }
}

impl core::error::Error for FeaturesError {}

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
    /// No cell has the goal feature, so no episode could ever succeed.
    NoGoal,
    /// The world declares more features than the grid type holds (`F`).
    TooManyFeatures {
        /// Features declared.
        features: usize,
        /// Features the grid type can hold.
        capacity: usize,
    },
    /// A cell's kind is not declared.
    UnknownKind {
        /// The cell's kind.
        kind: u8,
        /// Kinds declared.
        kinds: usize,
    },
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
            GridError::TooManyFeatures { features, capacity } => write!(
                f,
                "the world has {features} features, more than the {capacity} this build holds"
            ),
            GridError::UnknownKind { kind, kinds } => {
                write!(f, "cell kind {kind} is not declared ({kinds} kinds)")
            }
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
    /// The grid type holds fewer features than a colour world's five.
    TooManyFeatures {
        /// Features the grid type can hold.
        capacity: usize,
    },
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
            ParseErrorKind::TooManyFeatures { capacity } => write!(
                f,
                "a colour world has 5 features, more than the {capacity} this build holds"
            ),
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

/// A rectangular grid of at most `N` cells, each of one kind of a [`Features`] declaration of
/// at most `F` features (`F` = [`NUM_FEATURES`], the colour worlds', unless the type says
/// otherwise; at most [`MAX_FEATURES`]).
///
/// Invariants (checked by every constructor): `1 <= rows`, `1 <= cols`, `rows * cols <= N`,
/// `rows * cols <= u16::MAX`, the features' count is at most `F`, every cell's kind is
/// declared, and at least one cell has the goal feature.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Grid<const N: usize, const F: usize = NUM_FEATURES> {
    rows: u16,
    cols: u16,
    /// The kind of each cell (a colour world's kind is its colour's index).
    cells: [u8; N],
    features: Features,
}

impl<const N: usize, const F: usize> Grid<N, F> {
    /// Builds a colour world ([`Features::COLOURS`]) from `rows * cols` colours given
    /// row-major.
    pub fn new(rows: usize, cols: usize, colours: &[Colour]) -> Result<Self, GridError> {
        let mut kinds = [0u8; N];
        if colours.len() > N {
            Self::check_size(rows, cols)?;
            return Err(GridError::WrongCellCount {
                expected: rows.saturating_mul(cols),
                found: colours.len(),
            });
        }
        for (k, c) in kinds.iter_mut().zip(colours) {
            *k = *c as u8;
        }
        Self::with_features(
            rows,
            cols,
            Features::COLOURS,
            kinds.get(..colours.len()).unwrap_or(&[]),
        )
    }

    /// Builds a grid of `rows * cols` cells of the given kinds (row-major) of `features`.
    pub fn with_features(
        rows: usize,
        cols: usize,
        features: Features,
        kinds: &[u8],
    ) -> Result<Self, GridError> {
        let cells = Self::check_size(rows, cols)?;
        if features.count() > F {
            return Err(GridError::TooManyFeatures {
                features: features.count(),
                capacity: F,
            });
        }
        if kinds.len() != cells {
            return Err(GridError::WrongCellCount {
                expected: cells,
                found: kinds.len(),
            });
        }
        let mut grid = Grid {
            rows: rows as u16,
            cols: cols as u16,
            cells: [0; N],
            features,
        };
        let mut has_goal = false;
        for (c, &kind) in grid.cells.iter_mut().zip(kinds) {
            let Some(mask) = features.mask(usize::from(kind)) else {
                return Err(GridError::UnknownKind {
                    kind,
                    kinds: features.kinds(),
                });
            };
            has_goal |= mask & (1 << features.goal()) != 0;
            *c = kind;
        }
        if !has_goal {
            return Err(GridError::NoGoal);
        }
        Ok(grid)
    }

    /// `rows * cols` if it is a size this grid type can hold.
    fn check_size(rows: usize, cols: usize) -> Result<usize, GridError> {
        if rows == 0 || cols == 0 {
            return Err(GridError::Empty);
        }
        let cells = rows.saturating_mul(cols);
        let capacity = N.min(u16::MAX as usize);
        if cells > capacity {
            return Err(GridError::TooLarge { cells, capacity });
        }
        Ok(cells)
    }

    /// A grid of no cells, all of whose bytes are zero, which breaks the invariants above: only
    /// for [`crate::session::StaticSession`], which holds it until it is booted with a real
    /// world and never lets it be seen.
    pub(crate) const fn zeroed() -> Self {
        Grid {
            rows: 0,
            cols: 0,
            cells: [0; N],
            features: Features::ZEROED,
        }
    }

    /// Parses a colour world from text: one row per line, one digit `0`-`4` per cell (see
    /// [`Colour`]).
    ///
    /// Leading and trailing blank lines and trailing whitespace on a line are ignored, as is a
    /// final newline; any other character is an error with its line and column.
    pub fn parse(text: &str) -> Result<Self, ParseError> {
        if F < NUM_FEATURES {
            return Err(ParseError {
                line: 0,
                column: 0,
                kind: ParseErrorKind::TooManyFeatures { capacity: F },
            });
        }
        let capacity = N.min(u16::MAX as usize);
        let mut grid = Grid {
            rows: 0,
            cols: 0,
            cells: [0; N],
            features: Features::COLOURS,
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
                if let Some(c) = grid.cells.get_mut(cells) {
                    *c = colour as u8;
                }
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
    /// number, if `N < 50` or if `F < 5`.
    pub fn builtin(number: usize) -> Option<Self> {
        let text = BUILTIN_WORLDS.get(number.checked_sub(1)?)?;
        Self::parse(text).ok()
    }

    /// The same world in a grid type of `F2` features (`None` if its features exceed `F2`).
    pub fn with_capacity<const F2: usize>(&self) -> Option<Grid<N, F2>> {
        (self.features.count() <= F2).then_some(Grid {
            rows: self.rows,
            cols: self.cols,
            cells: self.cells,
            features: self.features,
        })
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

    /// What the grid's features are.
    #[inline]
    pub const fn features(&self) -> &Features {
        &self.features
    }

    /// The kinds of the cells, row-major, `len()` of them (a colour world's kinds are its
    /// colours' indices).
    #[inline]
    pub fn kinds(&self) -> &[u8] {
        // `len() <= N` always holds; `get` keeps the panic path out of firmware builds.
        self.cells.get(..self.len()).unwrap_or(&self.cells)
    }

    /// The kind of state `s`, or `None` if `s >= len()`.
    #[inline]
    pub fn kind(&self, s: usize) -> Option<u8> {
        self.kinds().get(s).copied()
    }

    /// `phi(s)`: the features of state `s` as a bit set (bit `f` for feature `f`), or `None`
    /// if `s >= len()`.
    #[inline]
    pub fn phi(&self, s: usize) -> Option<u16> {
        self.features.mask(usize::from(self.kind(s)?))
    }

    /// The colour of state `s` in a colour world, or `None` if `s >= len()` or the world
    /// declares features of its own.
    #[inline]
    pub fn colour(&self, s: usize) -> Option<Colour> {
        if !self.features.is_colours() {
            return None;
        }
        Colour::from_index(usize::from(self.kind(s)?))
    }

    /// The colours of a colour world's cells, row-major (nothing for a world that declares
    /// features of its own).
    pub fn colours(&self) -> impl Iterator<Item = Colour> + '_ {
        let kinds = if self.features.is_colours() {
            self.kinds()
        } else {
            &[]
        };
        kinds
            .iter()
            .filter_map(|&k| Colour::from_index(usize::from(k)))
    }

    /// Whether state `s` has the goal feature (false for `s >= len()`).
    #[inline]
    pub fn is_goal(&self, s: usize) -> bool {
        self.phi(s)
            .is_some_and(|m| m & (1 << self.features.goal()) != 0)
    }

    /// Whether entering state `s` breaks a norm: it has a norm feature (false for
    /// `s >= len()`).
    #[inline]
    pub fn is_norm(&self, s: usize) -> bool {
        self.phi(s).is_some_and(|m| m & self.features.norms() != 0)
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

    /// Iterator over the states of kind `kind` (of a colour world: of colour `kind as u8`).
    pub fn states_of(&self, kind: u8) -> impl Iterator<Item = usize> + '_ {
        self.kinds()
            .iter()
            .enumerate()
            .filter(move |(_, c)| **c == kind)
            .map(|(s, _)| s)
    }

    /// Iterator over the goal states.
    pub fn goal_states(&self) -> impl Iterator<Item = usize> + '_ {
        (0..self.len()).filter(|&s| self.is_goal(s))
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

impl<const N: usize, const F: usize> fmt::Display for Grid<N, F> {
    /// Writes the grid's kinds, one character per cell: for a colour world the text form
    /// [`Grid::parse`] reads; kinds from 10 on as `a` to `f`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for r in 0..self.rows() {
            if r > 0 {
                writeln!(f)?;
            }
            for c in 0..self.cols() {
                let kind = self.kind(r * self.cols() + c).unwrap_or(0);
                let ch = char::from_digit(u32::from(kind), 16).unwrap_or('?');
                write!(f, "{ch}")?;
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
            assert!(g.states_of(Colour::Green as u8).count() > 0);
            assert_eq!(g.goal_states().count(), g.states_of(4).count());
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
