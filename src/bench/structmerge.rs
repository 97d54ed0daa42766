//! The StructMerge benchmark: the parts of each test shape split into two groups, to be merged
//! back under noise and displacement, scored against the ground truth.

use crate::error::{read_text, write_file, Error, Result};

use crate::io::dataset::stable_hash;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;
use std::path::Path;

/// Value of a suite file's `format` field.
pub const SUITE_FORMAT: &str = "scores-structmerge";
/// Version of the suite file format; [`Suite::load`] accepts only this one.
pub const SUITE_VERSION: u32 = 1;
/// At most this many partitions per shape (paper: 12).
pub const MAX_PARTITIONS: usize = 12;

/// One benchmark case: a shape's parts split into groups `a` and `b` (part indices).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Case {
    /// Id of the shape.
    pub shape: String,
    /// Part indices of the first group (never empty).
    pub a: Vec<usize>,
    /// Part indices of the second group (never empty).
    pub b: Vec<usize>,
}

/// The benchmark's cases, as saved in a suite file (JSON).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Suite {
    /// Always [`SUITE_FORMAT`].
    pub format: String,
    /// Always [`SUITE_VERSION`].
    pub version: u32,
    /// Seed the partitions were drawn with.
    pub seed: u64,
    /// The cases, grouped by shape in the order the shapes were given.
    pub cases: Vec<Case>,
}

/// Up to [`MAX_PARTITIONS`] distinct two-group partitions of `n` parts (each group non-empty),
/// drawn from a generator seeded by the shape id and `seed`, so a shape's cases do not depend on
/// which other shapes are in the suite. All partitions are listed when there are fewer.
pub fn partitions(shape_id: &str, n: usize, seed: u64) -> Vec<Case> {
    if n < 2 {
        return vec![];
    }
    let mut rng = ChaCha8Rng::seed_from_u64(stable_hash(shape_id.as_bytes(), seed));
    // Partitions up to swapping the groups: 2^(n-1) - 1 of them.
    let total = if n >= 64 { u64::MAX } else { (1u64 << (n - 1)) - 1 };
    let mut masks = BTreeSet::new();
    if total as usize <= MAX_PARTITIONS {
        masks.extend(1..=total);
    } else {
        while masks.len() < MAX_PARTITIONS {
            // Group sizes uniform in 1..n-1, then a random subset of that size.
            let size = rng.random_range(1..n);
            let mut idx: Vec<usize> = (0..n).collect();
            idx.shuffle(&mut rng);
            let mut mask = 0u64;
            for &i in &idx[..size] {
                mask |= 1 << i;
            }
            // Canonical form: part n-1 always in group b.
            if mask >> (n - 1) & 1 == 1 {
                mask = !mask & ((1u64 << n) - 1);
            }
            masks.insert(mask);
        }
    }
    masks
        .into_iter()
        .map(|m| {
            let (a, b): (Vec<usize>, Vec<usize>) = (0..n).partition(|&i| m >> i & 1 == 1);
            Case {
                shape: shape_id.to_string(),
                a,
                b,
            }
        })
        .collect()
}

impl Suite {
    /// Builds the suite over `(shape id, part count)` pairs.
    pub fn generate<'a>(shapes: impl IntoIterator<Item = (&'a str, usize)>, seed: u64) -> Suite {
        Suite {
            format: SUITE_FORMAT.into(),
            version: SUITE_VERSION,
            seed,
            cases: shapes
                .into_iter()
                .flat_map(|(id, n)| partitions(id, n.min(63), seed))
                .collect(),
        }
    }

    /// Writes the suite as pretty-printed JSON.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        write_file(
            path,
            serde_json::to_string_pretty(self)
                .expect("suite serialises")
                .as_bytes(),
        )
    }

    /// Reads a suite file; errors when it is not valid JSON, not this format and version, or a
    /// case has an empty group.
    pub fn load(path: impl AsRef<Path>) -> Result<Suite> {
        let path = path.as_ref();
        let s: Suite = serde_json::from_str(&read_text(path)?)
            .map_err(|e| Error::parse(path, format!("line {}", e.line()), e.to_string()))?;
        if s.format != SUITE_FORMAT || s.version != SUITE_VERSION {
            return Err(Error::parse(
                path,
                "format",
                format!("not a {SUITE_FORMAT} v{SUITE_VERSION} file"),
            ));
        }
        for (i, c) in s.cases.iter().enumerate() {
            if c.a.is_empty() || c.b.is_empty() {
                return Err(Error::parse(path, format!("cases[{i}]"), "a group is empty"));
            }
        }
        Ok(s)
    }
}

pub use crate::geom::metrics::{box_error, merge_error, params_aligned_to};
pub use crate::geom::noise::{perturb_box, random_direction};

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::{Obb, Vec3};
    use nalgebra::Rotation3;

    #[test]
    fn partitions_are_distinct_complete_and_reproducible() {
        let p = partitions("chair-1", 9, 5);
        assert_eq!(p.len(), MAX_PARTITIONS);
        assert_eq!(p, partitions("chair-1", 9, 5));
        assert_ne!(p, partitions("chair-1", 9, 6));
        let mut seen = BTreeSet::new();
        for c in &p {
            assert!(!c.a.is_empty() && !c.b.is_empty());
            let mut all: Vec<usize> = c.a.iter().chain(c.b.iter()).copied().collect();
            all.sort();
            assert_eq!(all, (0..9).collect::<Vec<_>>());
            assert!(seen.insert(c.a.clone()));
        }
        // Few parts: every partition once (3 parts -> 3 partitions).
        assert_eq!(partitions("x", 3, 0).len(), 3);
        assert!(partitions("x", 1, 0).is_empty());
    }

    #[test]
    fn suite_round_trips() {
        let s = Suite::generate([("a", 4), ("b", 10)], 1);
        assert_eq!(s.cases.len(), 7 + 12);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("suite.json");
        s.save(&path).unwrap();
        assert_eq!(Suite::load(&path).unwrap(), s);
        std::fs::write(&path, "{\"format\": 1}").unwrap();
        assert!(Suite::load(&path).is_err());
    }

    #[test]
    fn box_error_ignores_parameterisation() {
        let r = Rotation3::from_euler_angles(0.2, 0.4, -0.3);
        let b = Obb::from_frame(
            Vec3::new(1.0, 2.0, 3.0),
            Vec3::new(0.2, 0.5, 1.0),
            r * Vec3::x(),
            r * Vec3::y(),
        );
        // The same box with axes relabelled and flipped.
        let relabel = Obb::from_frame(b.center, Vec3::new(0.5, 1.0, 0.2), -b.axes[1], b.axes[2]);
        assert!(relabel.corner_distance(&b) < 1e-12);
        assert!(box_error(&relabel, &b) < 1e-20);
        let moved = b.translated(&Vec3::new(0.1, 0.0, 0.0));
        assert!((box_error(&moved, &b) - 0.01).abs() < 1e-12);
        assert!((merge_error(&[moved, b], &[b, b]) - 0.01).abs() < 1e-12);
    }

    #[test]
    fn noise_scales_with_level() {
        let b = Obb::axis_aligned(Vec3::zeros(), Vec3::new(0.3, 0.3, 0.3));
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let mean_err = |level: f64, rng: &mut ChaCha8Rng| {
            (0..200)
                .map(|_| box_error(&perturb_box(&b, level, 1.0, rng), &b))
                .sum::<f64>()
                / 200.0
        };
        assert_eq!(perturb_box(&b, 0.0, 1.0, &mut rng), b);
        let small = mean_err(0.01, &mut rng);
        let large = mean_err(0.1, &mut rng);
        assert!(large > 20.0 * small, "{small} {large}");
        assert!((random_direction(&mut rng).norm() - 1.0).abs() < 1e-12);
    }
}
