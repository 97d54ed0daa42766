//! A dataset folder: `index.json` listing shape files (under `shapes/`) with their split.
//! Every importer writes one through [`DatasetWriter`].

use crate::error::{read_text, write_file, Error, Result};
use crate::io::json::save_shape;
use crate::io::staged::{ReplaceRule, StagedDir};
use crate::structure::Shape;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Name of the index file at the top of a dataset folder.
pub const INDEX_FILE: &str = "index.json";
/// Value of [`DatasetIndex::format`] in every index we write and accept.
pub const INDEX_FORMAT: &str = "scores-dataset";
/// Index format version we write; [`DatasetIndex::load`] accepts only this one.
pub const INDEX_VERSION: u32 = 1;

/// Which half of a dataset a shape belongs to; serialised as `"train"` / `"test"`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    /// Shapes to train on.
    Train,
    /// Held-out shapes for evaluation.
    Test,
}

/// One shape listed in a dataset's `index.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IndexEntry {
    /// The shape's id (also its file name, see [`check_id`]); unique within the dataset.
    pub id: String,
    /// Path of the shape file relative to the dataset folder.
    pub file: String,
    /// Split the shape belongs to.
    pub split: Split,
    /// The shape's category, if it has one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub category: Option<String>,
    /// Number of parts in the shape.
    pub parts: usize,
}

/// A source item that was not imported, and why.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Skipped {
    /// The source item (file name, shape index...).
    pub source: String,
    /// Why it was skipped, for the user.
    pub reason: String,
}

/// Contents of a dataset's `index.json`: the shapes with their split, and what was skipped.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DatasetIndex {
    /// Always [`INDEX_FORMAT`].
    pub format: String,
    /// Always [`INDEX_VERSION`].
    pub version: u32,
    /// Importer that made it (`grass`, `psb`, `obj`, `shapeassembly`).
    pub kind: String,
    /// The input it was made from, as given.
    pub source: String,
    /// How the split was made.
    pub split_rule: String,
    /// The shapes (sorted by id when written by [`DatasetWriter`]).
    pub shapes: Vec<IndexEntry>,
    /// Source items the importer left out (empty when the field is absent).
    #[serde(default)]
    pub skipped: Vec<Skipped>,
}

impl DatasetIndex {
    /// Reads `index.json` in the dataset folder `dir`. Errors when it is missing or malformed, has
    /// another format or version, or lies in the unfinished staging folder of an interrupted run.
    pub fn load(dir: impl AsRef<Path>) -> Result<Self> {
        let path = dir.as_ref().join(INDEX_FILE);
        crate::io::staged::check_not_staging(&path)?;
        let text = read_text(&path)?;
        let idx: DatasetIndex =
            serde_path_to_error::deserialize(&mut serde_json::Deserializer::from_str(&text))
                .map_err(|e| Error::parse(&path, e.path().to_string(), e.into_inner().to_string()))?;
        if idx.format != INDEX_FORMAT || idx.version != INDEX_VERSION {
            return Err(Error::parse(
                &path,
                "format",
                format!(
                    "{} v{} is not a {INDEX_FORMAT} v{INDEX_VERSION} index",
                    idx.format, idx.version
                ),
            ));
        }
        Ok(idx)
    }

    /// Entries of one split (all when `None`), in index order.
    pub fn entries(&self, split: Option<Split>) -> impl Iterator<Item = &IndexEntry> {
        self.shapes
            .iter()
            .filter(move |e| split.is_none_or(|s| e.split == s))
    }

    /// Loads the shapes of a split (all when `None`), in index order.
    pub fn load_shapes(&self, dir: impl AsRef<Path>, split: Option<Split>) -> Result<Vec<Shape>> {
        let dir = dir.as_ref();
        self.entries(split)
            .map(|e| crate::io::load_shape(dir.join(&e.file)))
            .collect()
    }

    /// Counts per split and category.
    pub fn counts(&self) -> BTreeMap<(Option<String>, Split), usize> {
        let mut m = BTreeMap::new();
        for e in &self.shapes {
            *m.entry((e.category.clone(), e.split)).or_insert(0) += 1;
        }
        m
    }
}

/// Longest shape id (ids name files and folders).
pub const MAX_ID_LEN: usize = 200;

/// Whether `id` can name a file and folder inside a dataset: not empty, not `.` or `..`, no
/// path separators or control characters, at most [`MAX_ID_LEN`] bytes.
pub fn check_id(id: &str) -> Result<()> {
    let bad = id.is_empty()
        || id == "."
        || id == ".."
        || id.len() > MAX_ID_LEN
        || id
            .chars()
            .any(|c| c == '/' || c == '\\' || c == ':' || c.is_control());
    if bad {
        return Err(Error::invalid(
            format!("shape id {id:?}"),
            format!(
                "cannot name a file: ids must be 1-{MAX_ID_LEN} bytes without '/', '\\', ':' or \
                 control characters, and not '.' or '..'"
            ),
        ));
    }
    Ok(())
}

/// `raw` turned into an id [`check_id`] accepts: unsafe characters become `_`, `.`/`..` get a
/// `_` in front, long ids are cut.
pub fn safe_id(raw: &str) -> String {
    let mut id: String = raw
        .chars()
        .map(|c| {
            if c == '/' || c == '\\' || c == ':' || c.is_control() {
                '_'
            } else {
                c
            }
        })
        .collect();
    if id.is_empty() || id == "." || id == ".." {
        id.insert(0, '_');
    }
    while id.len() > MAX_ID_LEN {
        id.pop();
    }
    id
}

/// Stable 64-bit FNV-1a hash: the same on every machine and release, unlike `DefaultHasher`.
pub fn stable_hash(bytes: &[u8], seed: u64) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64 ^ seed.wrapping_mul(0x9e37_79b9_7f4a_7c15);
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    // Final avalanche so nearby keys spread over [0, 1).
    h ^= h >> 33;
    h = h.wrapping_mul(0xff51_afd7_ed55_8ccd);
    h ^= h >> 33;
    h
}

/// Deterministic split from a key that identifies the shape's content (not its file position):
/// `Test` for a `test_fraction` share of keys.
pub fn split_for(key: &[u8], seed: u64, test_fraction: f64) -> Split {
    let u = (stable_hash(key, seed) >> 11) as f64 / (1u64 << 53) as f64;
    if u < test_fraction {
        Split::Test
    } else {
        Split::Train
    }
}

/// Writes shapes into a dataset folder and the index at the end, atomically: everything goes
/// into a staging sibling renamed into place by [`DatasetWriter::finish`], so a killed import
/// leaves the old dataset (or none) whole. Refuses to replace a folder that already has content
/// unless `overwrite` is set, and never one that is not a dataset or that holds the input.
pub struct DatasetWriter {
    stage: StagedDir,
    index: DatasetIndex,
}

/// What a dataset folder of this or an older release holds (a half-written one of an older
/// release lacks the index and can be replaced with `--force`).
const DATASET_ENTRIES: &[&str] = &[INDEX_FILE, "shapes"];

impl DatasetWriter {
    /// Starts writing a dataset into `dir` through a staging sibling. `kind`, `source` and
    /// `split_rule` go into the index as given. Errors when `dir` has content and `overwrite` is
    /// not set, when it is not a dataset folder of ours, or when it would hold the input `source`.
    pub fn create(
        dir: impl AsRef<Path>,
        kind: &str,
        source: &str,
        split_rule: &str,
        overwrite: bool,
    ) -> Result<Self> {
        let dir = dir.as_ref();
        let input = Path::new(source);
        let stage = StagedDir::begin(
            dir,
            "dataset",
            overwrite,
            ReplaceRule {
                own_entries: DATASET_ENTRIES,
            },
            &[input],
        )?;
        std::fs::create_dir_all(stage.path().join("shapes")).map_err(|e| Error::io(dir, e))?;
        Ok(DatasetWriter {
            stage,
            index: DatasetIndex {
                format: INDEX_FORMAT.into(),
                version: INDEX_VERSION,
                kind: kind.into(),
                source: source.into(),
                split_rule: split_rule.into(),
                shapes: vec![],
                skipped: vec![],
            },
        })
    }

    /// The folder being written (the staging folder until [`DatasetWriter::finish`]).
    pub fn dir(&self) -> &Path {
        self.stage.path()
    }

    /// Folder where a shape's side files (part meshes) go: `shapes/<id>/`.
    pub fn side_dir(&self, id: &str) -> PathBuf {
        self.stage.path().join("shapes").join(id)
    }

    /// Writes one shape as `shapes/<id>.json` and records it.
    pub fn add(&mut self, shape: &Shape, split: Split) -> Result<()> {
        check_id(&shape.id)?;
        let file = format!("shapes/{}.json", shape.id);
        if self.index.shapes.iter().any(|e| e.id == shape.id) {
            return Err(Error::invalid(
                format!("shape {}", shape.id),
                "id is used twice in one dataset",
            ));
        }
        save_shape(shape, self.stage.path().join(&file))?;
        self.index.shapes.push(IndexEntry {
            id: shape.id.clone(),
            file,
            split,
            category: shape.category.clone(),
            parts: shape.parts.len(),
        });
        Ok(())
    }

    /// Records a source item that was not imported, and why.
    pub fn skip(&mut self, source: impl Into<String>, reason: impl Into<String>) {
        self.index.skipped.push(Skipped {
            source: source.into(),
            reason: reason.into(),
        });
    }

    /// Writes `index.json` (shapes sorted by id, so the index does not depend on input order)
    /// and moves the dataset into place, replacing an old one whole.
    pub fn finish(mut self) -> Result<DatasetIndex> {
        self.index.shapes.sort_by(|a, b| a.id.cmp(&b.id));
        let text = serde_json::to_string_pretty(&self.index).expect("index serialises");
        write_file(self.stage.path().join(INDEX_FILE), text.as_bytes())?;
        self.stage.commit()?;
        Ok(self.index)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::{Obb, Vec3};
    use crate::structure::Part;

    #[test]
    fn split_is_deterministic_and_near_fraction() {
        let n = 5000;
        let test = (0..n)
            .filter(|i| split_for(format!("k{i}").as_bytes(), 7, 0.2) == Split::Test)
            .count();
        assert!((test as f64 / n as f64 - 0.2).abs() < 0.02, "{test}");
        assert_eq!(split_for(b"abc", 1, 0.2), split_for(b"abc", 1, 0.2));
        assert_eq!(stable_hash(b"", 0), stable_hash(b"", 0));
        assert_ne!(stable_hash(b"a", 0), stable_hash(b"b", 0));
    }

    #[test]
    fn writer_round_trip_and_refuses_foreign_folders() {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("ds");
        let mut w = DatasetWriter::create(&out, "test", "memory", "all train", false).unwrap();
        let s = Shape::new(
            "b",
            vec![Part::from_obb(Obb::axis_aligned(
                Vec3::zeros(),
                Vec3::new(1.0, 1.0, 1.0),
            ))],
            None,
        );
        w.add(&s, Split::Train).unwrap();
        assert!(w.add(&s, Split::Train).is_err());
        w.skip("x", "broken");
        let idx = w.finish().unwrap();
        let back = DatasetIndex::load(&out).unwrap();
        assert_eq!(back, idx);
        assert_eq!(back.load_shapes(&out, Some(Split::Train)).unwrap(), vec![s]);
        assert!(DatasetWriter::create(&out, "test", "memory", "", false).is_err());
        assert!(DatasetWriter::create(&out, "test", "memory", "", true).is_ok());
        let foreign = tmp.path().join("mine");
        std::fs::create_dir_all(&foreign).unwrap();
        std::fs::write(foreign.join("notes.txt"), "keep me").unwrap();
        assert!(DatasetWriter::create(&foreign, "test", "memory", "", true).is_err());
        assert_eq!(
            std::fs::read_to_string(foreign.join("notes.txt")).unwrap(),
            "keep me"
        );
    }
}
