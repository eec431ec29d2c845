//! Worlds and weights named on the command line: `builtin:1`, `builtin:2`, `builtin:3`, a
//! generated `random:RxC:SEED` or `random:RxC:SEED:F` ([`crate::world_gen`]), or the path of a
//! text file: a colour world in the format of [`tutelage_core::Grid::parse`], or a world that
//! declares its features ([`crate::declared`]).

use crate::Weights;
use crate::declared::{self, DeclError};
use crate::{FEATURES, HostGrid};
use tutelage_core::ParseError;

/// The names of a colour world's features, in feature order.
pub const COLOUR_NAMES: [&str; 5] = ["white", "blue", "orange", "yellow", "green"];

/// A world as a command loads it: its grid and the names of its features.
#[derive(Clone, Debug, PartialEq)]
pub struct World {
    /// The grid.
    pub grid: HostGrid,
    /// One name a feature, in feature order: a colour world's colours, a declared world's
    /// own, a generated one's `floor`, `room1`, ..., `goal`.
    pub names: Vec<String>,
}

/// A world or weights that cannot be loaded.
#[derive(Debug, thiserror::Error)]
pub enum WorldError {
    /// `builtin:` names no built-in world.
    #[error("unknown builtin world {spec:?}: use builtin:1, 2 or 3")]
    UnknownBuiltin {
        /// The spec.
        spec: String,
    },
    /// A `random:` world that cannot be generated.
    #[error(transparent)]
    Random(#[from] crate::world_gen::GenError),
    /// The world file cannot be read.
    #[error("cannot read world {path}")]
    Read {
        /// The file.
        path: String,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The world file is not a world.
    #[error("{path}: {error}")]
    Parse {
        /// The file.
        path: String,
        /// Where and why (its line and column are part of the sentence).
        error: ParseError,
    },
    /// The world file declares its features wrongly.
    #[error("{path}: {error}")]
    Declared {
        /// The file.
        path: String,
        /// Where and why.
        error: DeclError,
    },
    /// Not one weight a feature.
    #[error("expected {expected} comma-separated weights ({names}), got {count}")]
    WeightCount {
        /// How many the world has features.
        expected: usize,
        /// Their names, comma-separated.
        names: String,
        /// How many there are.
        count: usize,
    },
    /// A weight that is not a number.
    #[error("weight {index} ({text:?}) is not a number")]
    WeightNotNumber {
        /// Which, from 1.
        index: usize,
        /// Its text.
        text: String,
    },
    /// A weight that is infinite or NaN.
    #[error("weight {index} ({text:?}) is not finite")]
    WeightNotFinite {
        /// Which, from 1.
        index: usize,
        /// Its text.
        text: String,
    },
}

/// Loads the world named by `spec`.
pub fn load_world(spec: &str) -> Result<HostGrid, WorldError> {
    load(spec).map(|w| w.grid)
}

/// Loads the world named by `spec` with its features' names.
pub fn load(spec: &str) -> Result<World, WorldError> {
    if let Some(n) = spec.strip_prefix("builtin:") {
        let unknown = || WorldError::UnknownBuiltin {
            spec: spec.to_string(),
        };
        let n: usize = n.parse().map_err(|_| unknown())?;
        return Ok(coloured(HostGrid::builtin(n).ok_or_else(unknown)?));
    }
    if let Some(body) = spec.strip_prefix("random:") {
        let (grid, names) = crate::world_gen::parse_and_generate_named(body)?;
        return Ok(World { grid, names });
    }
    let text = std::fs::read_to_string(spec).map_err(|source| WorldError::Read {
        path: spec.to_string(),
        source,
    })?;
    if declared::is_declared(&text) {
        let d = declared::parse(&text).map_err(|error| WorldError::Declared {
            path: spec.to_string(),
            error,
        })?;
        return Ok(World {
            grid: d.grid,
            names: d.names,
        });
    }
    HostGrid::parse(&text)
        .map(coloured)
        .map_err(|error| WorldError::Parse {
            path: spec.to_string(),
            error,
        })
}

/// A colour world with its colours' names.
fn coloured(grid: HostGrid) -> World {
    World {
        grid,
        names: COLOUR_NAMES.map(String::from).to_vec(),
    }
}

/// Parses one comma-separated finite weight for each of the features `names` (in order); the
/// features the host holds beyond them get 0.
pub fn parse_weights(text: &str, names: &[String]) -> Result<Weights, WorldError> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    if parts.len() != names.len() || parts.len() > FEATURES {
        return Err(WorldError::WeightCount {
            expected: names.len(),
            names: names.join(","),
            count: parts.len(),
        });
    }
    let mut w = [0.0f32; FEATURES];
    for (i, (slot, part)) in w.iter_mut().zip(&parts).enumerate() {
        let (index, text) = (i + 1, part.to_string());
        let x: f32 = part.parse().map_err(|_| WorldError::WeightNotNumber {
            index,
            text: text.clone(),
        })?;
        if !x.is_finite() {
            return Err(WorldError::WeightNotFinite { index, text });
        }
        *slot = x;
    }
    Ok(w)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn worlds() {
        assert_eq!(load_world("builtin:1").unwrap().len(), 50);
        for bad in ["builtin:4", "builtin:x"] {
            assert!(
                matches!(load_world(bad), Err(WorldError::UnknownBuiltin { spec }) if spec == bad)
            );
        }
        let e = load_world("/nonexistent/world.txt").unwrap_err();
        assert!(matches!(e, WorldError::Read { .. }), "{e}");
        assert!(e.to_string().contains("cannot read world"));
        let dir = std::env::temp_dir().join(format!("tutelage-ws-{}", std::process::id()));
        std::fs::write(&dir, "0104\n0150\n").unwrap();
        let e = load_world(dir.to_str().unwrap()).unwrap_err();
        assert!(matches!(e, WorldError::Parse { .. }), "{e}");
        assert!(e.to_string().contains("line 2, column 3"), "{e}");
        std::fs::remove_file(&dir).ok();
    }

    #[test]
    fn weights() {
        let names = COLOUR_NAMES.map(String::from);
        assert_eq!(
            parse_weights("1,-2, 3,0.5,1e1", &names).unwrap()[..5],
            [1.0, -2.0, 3.0, 0.5, 10.0]
        );
        let e = parse_weights("1,2,3,4", &names).unwrap_err();
        assert!(matches!(e, WorldError::WeightCount { count: 4, .. }));
        assert_eq!(
            e.to_string(),
            "expected 5 comma-separated weights (white,blue,orange,yellow,green), got 4"
        );
        assert!(matches!(
            parse_weights("1,2,3,4,x", &names),
            Err(WorldError::WeightNotNumber { index: 5, .. })
        ));
        for bad in ["1,2,3,4,inf", "1,2,3,4,NaN"] {
            assert!(matches!(
                parse_weights(bad, &names),
                Err(WorldError::WeightNotFinite { index: 5, .. })
            ));
        }
        let eight: Vec<String> = (0..8).map(|i| format!("f{i}")).collect();
        let w = parse_weights("1,2,3,4,5,6,7,8", &eight).unwrap();
        assert_eq!(w[7], 8.0);
        assert!(w[8..].iter().all(|&x| x == 0.0));
        assert!(parse_weights("1,2,3,4,5", &eight).is_err());
    }

    #[test]
    fn declared_files_load_with_their_names() {
        let dir = std::env::temp_dir().join(format!("tutelage-decl-{}", std::process::id()));
        std::fs::write(
            &dir,
            "features: a b\ngoal: b\ncell . a\ncell G b\n---\n.G\n",
        )
        .unwrap();
        let w = load(dir.to_str().unwrap()).unwrap();
        assert_eq!(w.names, ["a", "b"]);
        assert_eq!(w.grid.features().count(), 2);
        std::fs::write(&dir, "features: a b\ngoal: b\ncell . a\n---\n.G\n").unwrap();
        let e = load(dir.to_str().unwrap()).unwrap_err();
        assert!(e.to_string().contains("line 5, column 2"), "{e}");
        std::fs::remove_file(&dir).ok();
    }
}
