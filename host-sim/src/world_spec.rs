//! Worlds and weights named on the command line: `builtin:1`, `builtin:2`, `builtin:3`, a
//! generated `random:RxC:SEED` ([`crate::world_gen`]), or the path of a text file in the format
//! of [`tutelage_core::Grid::parse`].

use crate::HostGrid;
use tutelage_core::{ParseError, Weights};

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
    /// Not five weights.
    #[error("expected 5 comma-separated weights (white,blue,orange,yellow,green), got {count}")]
    WeightCount {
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
    if let Some(n) = spec.strip_prefix("builtin:") {
        let unknown = || WorldError::UnknownBuiltin {
            spec: spec.to_string(),
        };
        let n: usize = n.parse().map_err(|_| unknown())?;
        return HostGrid::builtin(n).ok_or_else(unknown);
    }
    if let Some(body) = spec.strip_prefix("random:") {
        return Ok(crate::world_gen::parse_and_generate(body)?);
    }
    let text = std::fs::read_to_string(spec).map_err(|source| WorldError::Read {
        path: spec.to_string(),
        source,
    })?;
    HostGrid::parse(&text).map_err(|error| WorldError::Parse {
        path: spec.to_string(),
        error,
    })
}

/// Parses five comma-separated finite weights `W0,W1,W2,W3,W4` (white, blue, orange, yellow,
/// green).
pub fn parse_weights(text: &str) -> Result<Weights, WorldError> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    if parts.len() != 5 {
        return Err(WorldError::WeightCount { count: parts.len() });
    }
    let mut w = [0.0f32; 5];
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
        assert_eq!(
            parse_weights("1,-2, 3,0.5,1e1").unwrap(),
            [1.0, -2.0, 3.0, 0.5, 10.0]
        );
        assert!(matches!(
            parse_weights("1,2,3,4"),
            Err(WorldError::WeightCount { count: 4 })
        ));
        assert!(matches!(
            parse_weights("1,2,3,4,x"),
            Err(WorldError::WeightNotNumber { index: 5, .. })
        ));
        for bad in ["1,2,3,4,inf", "1,2,3,4,NaN"] {
            assert!(matches!(
                parse_weights(bad),
                Err(WorldError::WeightNotFinite { index: 5, .. })
            ));
        }
    }
}
