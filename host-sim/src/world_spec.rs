//! Worlds and weights named on the command line: `builtin:1`, `builtin:2`, `builtin:3`, or the
//! path of a text file in the format of [`tutelage_core::world::Grid::parse`].

use crate::HostGrid;
use anyhow::{Context, anyhow, bail};
use tutelage_core::learn::Weights;

/// Loads the world named by `spec`.
pub fn load_world(spec: &str) -> anyhow::Result<HostGrid> {
    if let Some(n) = spec.strip_prefix("builtin:") {
        let n: usize = n
            .parse()
            .map_err(|_| anyhow!("unknown builtin world {spec:?}: use builtin:1, 2 or 3"))?;
        return HostGrid::builtin(n)
            .ok_or_else(|| anyhow!("unknown builtin world {spec:?}: use builtin:1, 2 or 3"));
    }
    let text =
        std::fs::read_to_string(spec).with_context(|| format!("cannot read world {spec}"))?;
    HostGrid::parse(&text).map_err(|e| anyhow!("{spec}: {e}"))
}

/// Parses five comma-separated finite weights `W0,W1,W2,W3,W4` (white, blue, orange, yellow,
/// green).
pub fn parse_weights(text: &str) -> anyhow::Result<Weights> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    if parts.len() != 5 {
        bail!(
            "expected 5 comma-separated weights (white,blue,orange,yellow,green), got {}",
            parts.len()
        );
    }
    let mut w = [0.0f32; 5];
    for (i, (slot, part)) in w.iter_mut().zip(&parts).enumerate() {
        let x: f32 = part
            .parse()
            .map_err(|_| anyhow!("weight {} ({part:?}) is not a number", i + 1))?;
        if !x.is_finite() {
            bail!("weight {} ({part:?}) is not finite", i + 1);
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
        assert!(load_world("builtin:4").is_err());
        assert!(load_world("builtin:x").is_err());
        let e = load_world("/nonexistent/world.txt").unwrap_err();
        assert!(format!("{e:#}").contains("cannot read world"));
        let dir = std::env::temp_dir().join(format!("tutelage-ws-{}", std::process::id()));
        std::fs::write(&dir, "0104\n0150\n").unwrap();
        let e = load_world(dir.to_str().unwrap()).unwrap_err().to_string();
        assert!(e.contains("line 2, column 3"), "{e}");
        std::fs::remove_file(&dir).ok();
    }

    #[test]
    fn weights() {
        assert_eq!(
            parse_weights("1,-2, 3,0.5,1e1").unwrap(),
            [1.0, -2.0, 3.0, 0.5, 10.0]
        );
        assert!(parse_weights("1,2,3,4").is_err());
        assert!(parse_weights("1,2,3,4,x").is_err());
        assert!(parse_weights("1,2,3,4,inf").is_err());
        assert!(parse_weights("1,2,3,4,NaN").is_err());
    }
}
