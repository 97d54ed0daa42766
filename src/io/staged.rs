//! Atomic result folders and files: everything is written into a hidden sibling and renamed
//! into place only when complete, so a failed or killed command never leaves a folder that
//! looks finished, and `--force` replaces a result whole instead of mixing old and new files.
//!
//! Entry points: [`StagedDir`] for result folders and datasets, [`write_new_file`] for single
//! files (pictures, exports), [`check_not_staging`] for readers.
//!
//! A finished folder carries [`MARKER_FILE`], which names what wrote it; `--force` replaces
//! only folders with that marker (or layouts listed by the caller), never a folder of the
//! user's own files.

use crate::error::{write_file, Error, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The completion marker in every finished result folder.
pub const MARKER_FILE: &str = ".scores-complete";
const MARKER_FORMAT: &str = "scores-result";
/// Staging folders and files are named `.<name>.scores-partial-<pid>-<n>`.
const STAGING_TAG: &str = ".scores-partial-";
const RETIRED_TAG: &str = ".scores-replaced-";

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Marker {
    format: String,
    /// What wrote the folder (`compose`, `dataset`, `complete`, ...).
    kind: String,
    version: String,
}

/// Whether a path component is one of our staging names.
fn is_staging_name(name: &str) -> bool {
    name.starts_with('.') && (name.contains(STAGING_TAG) || name.contains(RETIRED_TAG))
}

/// Refuses paths inside a staging folder (the remains of a killed run), so readers never take
/// a half-written result as valid.
pub fn check_not_staging(path: &Path) -> Result<()> {
    for c in path.components() {
        if let std::path::Component::Normal(name) = c {
            if is_staging_name(&name.to_string_lossy()) {
                return Err(Error::invalid(
                    path.display().to_string(),
                    "lies in the unfinished output of an interrupted run; run the command again",
                ));
            }
        }
    }
    Ok(())
}

/// The kind recorded in a finished folder's marker, if it has one.
pub fn finished_kind(dir: &Path) -> Option<String> {
    let text = std::fs::read_to_string(dir.join(MARKER_FILE)).ok()?;
    let m: Marker = serde_json::from_str(&text).ok()?;
    (m.format == MARKER_FORMAT).then_some(m.kind)
}

fn unique_sibling(target: &Path, tag: &str) -> Result<PathBuf> {
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let name = target
        .file_name()
        .ok_or_else(|| Error::invalid(target.display().to_string(), "is not a file or folder name"))?
        .to_string_lossy()
        .into_owned();
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let parent = target.parent().filter(|p| !p.as_os_str().is_empty());
    let sibling = format!(".{name}{tag}{}-{n}", std::process::id());
    Ok(parent.map_or_else(|| PathBuf::from(&sibling), |p| p.join(&sibling)))
}

/// Removes staging siblings of `target` left by processes that no longer run (Linux: checked
/// in /proc; elsewhere nothing is removed).
fn remove_stale_siblings(target: &Path) {
    let Some(name) = target.file_name().map(|n| n.to_string_lossy().into_owned()) else {
        return;
    };
    let parent = match target.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let Ok(entries) = std::fs::read_dir(&parent) else {
        return;
    };
    for entry in entries.flatten() {
        let entry_name = entry.file_name().to_string_lossy().into_owned();
        for tag in [STAGING_TAG, RETIRED_TAG] {
            let prefix = format!(".{name}{tag}");
            let Some(rest) = entry_name.strip_prefix(&prefix) else {
                continue;
            };
            let pid = rest.split('-').next().and_then(|p| p.parse::<u32>().ok());
            let dead = pid.is_some_and(|pid| {
                pid != std::process::id()
                    && cfg!(target_os = "linux")
                    && !Path::new(&format!("/proc/{pid}")).exists()
            });
            if dead {
                let p = entry.path();
                let _ = if p.is_dir() {
                    std::fs::remove_dir_all(&p)
                } else {
                    std::fs::remove_file(&p)
                };
            }
        }
    }
}

/// A result folder being written. Write into [`StagedDir::path`], then [`StagedDir::commit`];
/// dropped without a commit (an error), the staging folder is removed.
#[derive(Debug)]
pub struct StagedDir {
    target: PathBuf,
    staging: PathBuf,
    kind: String,
    committed: bool,
}

/// What may be replaced by `--force` besides folders carrying our marker.
#[derive(Debug, Clone, Copy, Default)]
pub struct ReplaceRule<'a> {
    /// Entry names a folder of this kind may hold when it was written by an older release or
    /// killed half-way (e.g. a dataset: `index.json`, `shapes`). A folder holding only these
    /// counts as ours.
    pub own_entries: &'a [&'a str],
}

impl StagedDir {
    /// Starts writing `target`. An existing non-empty `target` needs `force`, and then must be
    /// one of ours (our marker, or holding only `rule.own_entries`); `protected` paths (the
    /// command's inputs) must not lie inside it.
    pub fn begin(
        target: impl AsRef<Path>,
        kind: &str,
        force: bool,
        rule: ReplaceRule<'_>,
        protected: &[&Path],
    ) -> Result<Self> {
        let target = target.as_ref().to_path_buf();
        check_not_staging(&target)?;
        if target.exists() && !target.is_dir() {
            return Err(Error::invalid(
                target.display().to_string(),
                "is a file, not a folder; choose another output folder",
            ));
        }
        if target.is_dir() {
            if let Ok(canon) = std::fs::canonicalize(&target) {
                for p in protected {
                    if std::fs::canonicalize(p).is_ok_and(|p| p.starts_with(&canon)) {
                        return Err(Error::invalid(
                            target.display().to_string(),
                            format!(
                                "holds the input {}; writing here would overwrite it, choose another output folder",
                                p.display()
                            ),
                        ));
                    }
                }
            }
            let entries: Vec<String> = std::fs::read_dir(&target)
                .map_err(|e| Error::io(&target, e))?
                .filter_map(|e| e.ok())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .collect();
            if !entries.is_empty() {
                let ours = finished_kind(&target).is_some()
                    || (!rule.own_entries.is_empty()
                        && entries
                            .iter()
                            .all(|e| e == MARKER_FILE || rule.own_entries.contains(&e.as_str())));
                if !force {
                    return Err(Error::invalid(
                        target.display().to_string(),
                        if ours {
                            "holds results of an earlier run; choose another folder or pass --force to replace them"
                        } else {
                            "is not empty; choose another output folder"
                        },
                    ));
                }
                if !ours {
                    return Err(Error::invalid(
                        target.display().to_string(),
                        format!(
                            "is not empty and was not written by scores (no {MARKER_FILE}); \
                             refusing to replace it even with --force, choose another output folder"
                        ),
                    ));
                }
            }
        }
        remove_stale_siblings(&target);
        let staging = unique_sibling(&target, STAGING_TAG)?;
        std::fs::create_dir_all(&staging).map_err(|e| Error::io(&staging, e))?;
        Ok(StagedDir {
            target,
            staging,
            kind: kind.into(),
            committed: false,
        })
    }

    /// Where to write: the staging folder.
    pub fn path(&self) -> &Path {
        &self.staging
    }

    /// The folder the result will have once committed.
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// Writes the marker and renames the staging folder to the target (replacing an old one).
    pub fn commit(mut self) -> Result<PathBuf> {
        let marker = Marker {
            format: MARKER_FORMAT.into(),
            kind: self.kind.clone(),
            version: env!("CARGO_PKG_VERSION").into(),
        };
        let text = serde_json::to_string_pretty(&marker).expect("marker serialises");
        write_file(self.staging.join(MARKER_FILE), text.as_bytes())?;
        let retired = if self.target.exists() {
            let r = unique_sibling(&self.target, RETIRED_TAG)?;
            std::fs::rename(&self.target, &r).map_err(|e| Error::io(&self.target, e))?;
            Some(r)
        } else {
            None
        };
        if let Err(e) = std::fs::rename(&self.staging, &self.target) {
            if let Some(r) = &retired {
                let _ = std::fs::rename(r, &self.target);
            }
            return Err(Error::io(&self.target, e));
        }
        self.committed = true;
        if let Some(r) = retired {
            let _ = std::fs::remove_dir_all(r);
        }
        Ok(self.target.clone())
    }
}

impl Drop for StagedDir {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_dir_all(&self.staging);
        }
    }
}

/// Writes one output file atomically (a temporary sibling renamed into place). An existing
/// file needs `force`; a path equal to one of `protected` (the inputs) is always refused.
pub fn write_new_file(path: &Path, bytes: &[u8], force: bool, protected: &[&Path]) -> Result<()> {
    check_new_file(path, force, protected)?;
    write_file_atomic(path, bytes)
}

/// The checks of [`write_new_file`] without writing, to run before any work is done.
pub fn check_new_file(path: &Path, force: bool, protected: &[&Path]) -> Result<()> {
    check_not_staging(path)?;
    if let Ok(canon) = std::fs::canonicalize(path) {
        if protected
            .iter()
            .any(|p| std::fs::canonicalize(p).is_ok_and(|p| p == canon))
        {
            return Err(Error::invalid(
                path.display().to_string(),
                "is an input of this command; choose another output name",
            ));
        }
    }
    if path.is_dir() {
        return Err(Error::invalid(
            path.display().to_string(),
            "is a folder; give a file name",
        ));
    }
    if path.exists() && !force {
        return Err(Error::invalid(
            path.display().to_string(),
            "exists; choose another output name or pass --force to replace it",
        ));
    }
    Ok(())
}

/// Writes `bytes` to a temporary sibling and renames it over `path`.
pub fn write_file_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = unique_sibling(path, STAGING_TAG)?;
    write_file(&tmp, bytes)?;
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        Error::io(path, e)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_dropped_stage_leaves_nothing_and_a_commit_replaces_whole() {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("run");
        {
            let s = StagedDir::begin(&out, "test", false, ReplaceRule::default(), &[]).unwrap();
            std::fs::write(s.path().join("a.txt"), "half").unwrap();
        }
        assert!(!out.exists());
        assert_eq!(std::fs::read_dir(tmp.path()).unwrap().count(), 0);

        let s = StagedDir::begin(&out, "test", false, ReplaceRule::default(), &[]).unwrap();
        std::fs::write(s.path().join("old.txt"), "old").unwrap();
        s.commit().unwrap();
        assert_eq!(finished_kind(&out).as_deref(), Some("test"));
        let err = StagedDir::begin(&out, "test", false, ReplaceRule::default(), &[]).unwrap_err();
        assert!(err.to_string().contains("--force"), "{err}");

        let s = StagedDir::begin(&out, "test", true, ReplaceRule::default(), &[]).unwrap();
        std::fs::write(s.path().join("new.txt"), "new").unwrap();
        // Until the commit the old result is whole.
        assert!(out.join("old.txt").exists());
        s.commit().unwrap();
        assert!(
            !out.join("old.txt").exists(),
            "old files were left beside the new ones"
        );
        assert!(out.join("new.txt").exists());
        assert_eq!(std::fs::read_dir(tmp.path()).unwrap().count(), 1);
    }

    #[test]
    fn foreign_folders_and_inputs_are_never_replaced() {
        let tmp = tempfile::tempdir().unwrap();
        let mine = tmp.path().join("mine");
        std::fs::create_dir_all(&mine).unwrap();
        std::fs::write(mine.join("notes.txt"), "keep").unwrap();
        let err = StagedDir::begin(&mine, "test", true, ReplaceRule::default(), &[]).unwrap_err();
        assert!(err.to_string().contains("not written by scores"), "{err}");
        // A half-written dataset of an older release counts as ours by its layout.
        let half = tmp.path().join("half");
        std::fs::create_dir_all(half.join("shapes")).unwrap();
        let rule = ReplaceRule {
            own_entries: &["shapes", "index.json"],
        };
        StagedDir::begin(&half, "dataset", true, rule, &[])
            .unwrap()
            .commit()
            .unwrap();
        // An input inside the folder protects it even from --force.
        let s = StagedDir::begin(&half, "dataset", false, rule, &[]);
        assert!(s.is_err());
        std::fs::write(half.join("input.json"), "{}").unwrap();
        let input = half.join("input.json");
        let err = StagedDir::begin(&half, "dataset", true, rule, &[&input]).unwrap_err();
        assert!(err.to_string().contains("holds the input"), "{err}");
        assert!(check_not_staging(Path::new("a/.run.scores-partial-12-0/x.json")).is_err());
        assert!(check_not_staging(Path::new("a/run/x.json")).is_ok());
    }

    #[test]
    fn new_files_need_force_and_never_replace_inputs() {
        let tmp = tempfile::tempdir().unwrap();
        let p = tmp.path().join("x.png");
        write_new_file(&p, b"one", false, &[]).unwrap();
        assert!(write_new_file(&p, b"two", false, &[]).is_err());
        write_new_file(&p, b"two", true, &[]).unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"two");
        assert!(write_new_file(&p, b"three", true, &[&p]).is_err());
        assert_eq!(std::fs::read_dir(tmp.path()).unwrap().count(), 1);
    }
}
