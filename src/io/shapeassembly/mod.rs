//! Importer of ShapeAssembly programs (Jones et al., SIGGRAPH Asia 2020): PartNet chairs, tables
//! and storage furniture written as hierarchical cuboid programs.
//!
//! A program is parsed ([`parse`]), every block is executed in its own frame with the published
//! interpreter's semantics ([`exec`]) and mapped onto the cuboid it refines ([`world`]); the
//! leaf-level cuboids become the parts of a shape whose hierarchy follows the blocks, with
//! `reflect`/`translate` groups as symmetry nodes ([`hierarchy`]). [`checks`] measures the
//! programs' own facts on the result. Shapes are y-up (height is the second dimension).

pub mod checks;
pub mod exec;
pub mod hierarchy;
pub mod parse;
pub mod world;

pub use checks::{CheckSummary, Checks};
pub use exec::{ExecError, FailKind};
pub use hierarchy::{build_shape, HierarchyStats};
pub use parse::{parse_program, Program};
pub use world::{execute, Executed};

use super::dataset::{split_for, DatasetWriter, Split};
use super::{ImportOptions, ImportReport};
use crate::error::{read_text, Error, Result};
use crate::structure::builder::BuildOptions;
use crate::structure::Shape;
use rayon::prelude::*;
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

/// The folder of the authors' train/validation lists.
pub const SPLITS_DIR: &str = "splits";

/// A program turned into a shape, with what was measured on the way.
#[derive(Debug, Clone)]
pub struct Converted {
    /// The shape: one part per leaf-level cuboid, with its hierarchy.
    pub shape: Shape,
    /// The program's own facts measured on the executed result.
    pub checks: Checks,
    /// How the `reflect`/`translate` groups ended up in the hierarchy.
    pub stats: HierarchyStats,
}

/// Why a program was not converted: the kind (to group reasons) and the full message, which
/// names the file, the line and the statement.
#[derive(Debug, Clone, PartialEq)]
pub struct Failure {
    /// What kind of problem it was.
    pub kind: FailKind,
    /// The full error, naming the file, the line and the statement.
    pub message: String,
}

impl Failure {
    fn exec(path: &Path, e: ExecError) -> Failure {
        Failure {
            kind: e.kind,
            message: exec_error(path, &e).to_string(),
        }
    }
}

/// The library error for an execution problem in the file at `path`.
pub fn exec_error(path: &Path, e: &ExecError) -> Error {
    let stmt = if e.stmt.is_empty() {
        String::new()
    } else {
        format!(" {}:", parse::quote(&e.stmt))
    };
    Error::parse(
        path,
        format!("line {}", e.line),
        format!("{}:{stmt} {}", e.block, e.message),
    )
}

/// Reads and parses a program file.
pub fn load_program(path: impl AsRef<Path>) -> Result<Program> {
    let path = path.as_ref();
    parse_program(&read_text(path)?, path)
}

/// Parses, executes and builds the shape of program text (`path` names it in errors).
pub fn convert_text(
    text: &str,
    path: &Path,
    id: &str,
    category: Option<&str>,
    opts: &BuildOptions,
) -> std::result::Result<Converted, Failure> {
    let program = parse_program(text, path).map_err(|e| Failure {
        kind: FailKind::Parse,
        message: e.to_string(),
    })?;
    let exec = execute(&program).map_err(|e| Failure::exec(path, e))?;
    let (shape, stats) = build_shape(&exec, id, category, opts).map_err(|e| Failure::exec(path, e))?;
    Ok(Converted {
        shape,
        checks: exec.checks,
        stats,
    })
}

/// Converts one program file; errors name the file, the line and the statement.
pub fn convert_file(path: impl AsRef<Path>, id: &str, category: Option<&str>) -> Result<Converted> {
    let path = path.as_ref();
    let text = read_text(path)?;
    convert_text(&text, path, id, category, &BuildOptions::default())
        .map_err(|f| Error::parse(path, "program", f.message))
}

/// Category folders of the data folder (every folder but `splits/` that holds `.txt` files).
fn categories(input: &Path) -> Result<Vec<String>> {
    let mut cats = Vec::new();
    for entry in std::fs::read_dir(input).map_err(|e| Error::io(input, e))? {
        let entry = entry.map_err(|e| Error::io(input, e))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        if name == SPLITS_DIR || !entry.path().is_dir() {
            continue;
        }
        if !program_files(&entry.path())?.is_empty() {
            cats.push(name);
        }
    }
    cats.sort();
    Ok(cats)
}

/// The `.txt` files of a folder, sorted by name.
fn program_files(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))? {
        let path = entry.map_err(|e| Error::io(dir, e))?.path();
        if path.is_file() && path.extension().is_some_and(|e| e == "txt") {
            files.push(path);
        }
    }
    files.sort();
    Ok(files)
}

/// The authors' split of a category: file stem -> split (`train.txt` -> train, `val.txt` ->
/// test). Returns also how many ids are in both lists (the first, train, wins).
fn read_split(input: &Path, category: &str) -> Result<(HashMap<String, Split>, usize)> {
    let mut map = HashMap::new();
    let mut both = 0;
    for (file, split) in [("train.txt", Split::Train), ("val.txt", Split::Test)] {
        let path = input.join(SPLITS_DIR).join(category).join(file);
        if !path.exists() {
            continue;
        }
        for id in read_text(&path)?.lines().map(str::trim).filter(|l| !l.is_empty()) {
            if map
                .insert(id.to_string(), split)
                .is_some_and(|prev| prev != split)
            {
                map.insert(id.to_string(), Split::Train);
                both += 1;
            }
        }
    }
    Ok((map, both))
}

struct Job {
    category: usize,
    path: PathBuf,
    stem: String,
}

#[derive(Default)]
struct CategoryCounts {
    train: usize,
    test: usize,
    skipped: usize,
    reasons: BTreeMap<FailKind, usize>,
    unsplit: usize,
    split_conflicts: usize,
    split_without_file: usize,
}

/// Imports a ShapeAssembly data folder (`chair/`, `table/`, `storage/` of program files and
/// `splits/<category>/{train,val}.txt`) into a dataset folder `out`. Shape ids are
/// `<category>-<file stem>`. Programs that cannot be read, parsed or executed are listed in the
/// index's `skipped` with the reason; the import goes on.
pub fn import(input: &Path, out: &Path, opts: &ImportOptions) -> Result<ImportReport> {
    if !input.is_dir() {
        return Err(Error::invalid(
            input.display().to_string(),
            "is not a folder (expected a ShapeAssembly data folder with chair/, table/, storage/ and splits/)",
        ));
    }
    let mut cats = categories(input)?;
    if cats.is_empty() {
        return Err(Error::invalid(
            input.display().to_string(),
            "holds no category folder of .txt programs",
        ));
    }
    if let Some(want) = &opts.category {
        if !cats.contains(want) {
            return Err(Error::invalid(
                input.display().to_string(),
                format!("has no category {want:?} (it has {})", cats.join(", ")),
            ));
        }
        cats.retain(|c| c == want);
    }
    let mut counts: Vec<CategoryCounts> = cats.iter().map(|_| CategoryCounts::default()).collect();
    let mut splits = Vec::with_capacity(cats.len());
    let mut jobs = Vec::new();
    for (ci, cat) in cats.iter().enumerate() {
        let (split, both) = read_split(input, cat)?;
        counts[ci].split_conflicts = both;
        let files = program_files(&input.join(cat))?;
        let stems: std::collections::HashSet<String> = files
            .iter()
            .filter_map(|f| f.file_stem().map(|s| s.to_string_lossy().into_owned()))
            .collect();
        counts[ci].split_without_file = split.keys().filter(|k| !stems.contains(*k)).count();
        for path in files {
            let stem = path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            jobs.push(Job {
                category: ci,
                path,
                stem,
            });
        }
        splits.push(split);
    }
    let mut writer = DatasetWriter::create(
        out,
        "shapeassembly",
        &input.display().to_string(),
        &format!(
            "the authors' split: splits/<category>/train.txt -> train, val.txt -> test; programs in neither: hash split (seed {}, test fraction {})",
            opts.seed, opts.test_fraction
        ),
        opts.overwrite,
    )?;
    let build = BuildOptions::default();
    let results: Vec<std::result::Result<Converted, Failure>> = jobs
        .par_iter()
        .map(|job| {
            let cat = &cats[job.category];
            let text = read_text(&job.path).map_err(|e| Failure {
                kind: if matches!(e, Error::Io { .. }) {
                    FailKind::Unreadable
                } else {
                    FailKind::Parse
                },
                message: e.to_string(),
            })?;
            convert_text(
                &text,
                &job.path,
                &format!("{cat}-{}", job.stem),
                Some(cat),
                &build,
            )
        })
        .collect();
    let mut summary = CheckSummary::default();
    let mut hstats = HierarchyStats::default();
    for (job, result) in jobs.iter().zip(results) {
        let c = &mut counts[job.category];
        let cat = &cats[job.category];
        match result {
            Ok(conv) => {
                let split = match splits[job.category].get(&job.stem) {
                    Some(s) => *s,
                    None => {
                        c.unsplit += 1;
                        split_for(conv.shape.id.as_bytes(), opts.seed, opts.test_fraction)
                    }
                };
                match split {
                    Split::Train => c.train += 1,
                    Split::Test => c.test += 1,
                }
                writer.add(&conv.shape, split)?;
                summary.add(&conv.checks);
                hstats.add(&conv.stats);
            }
            Err(f) => {
                c.skipped += 1;
                *c.reasons.entry(f.kind).or_insert(0) += 1;
                let file = job
                    .path
                    .file_name()
                    .map(|f| f.to_string_lossy().into_owned())
                    .unwrap_or_default();
                writer.skip(format!("{cat}/{file}"), f.message);
            }
        }
    }
    let index = writer.finish()?;
    let mut notes = Vec::new();
    for (cat, c) in cats.iter().zip(&counts) {
        notes.push(format!(
            "{cat}: {} imported ({} train, {} test), {} skipped",
            c.train + c.test,
            c.train,
            c.test,
            c.skipped
        ));
        if !c.reasons.is_empty() {
            let mut r: Vec<(&FailKind, &usize)> = c.reasons.iter().collect();
            r.sort_by(|a, b| b.1.cmp(a.1).then(a.0.cmp(b.0)));
            let r: Vec<String> = r.iter().map(|(k, n)| format!("{} {n}", k.name())).collect();
            notes.push(format!("  skip reasons: {}", r.join(", ")));
        }
        if c.unsplit > 0 {
            notes.push(format!(
                "  {} programs are in neither split list: split by hash (seed {}, test fraction {})",
                c.unsplit, opts.seed, opts.test_fraction
            ));
        }
        if c.split_conflicts > 0 {
            notes.push(format!(
                "  {} ids are in both split lists: taken as train",
                c.split_conflicts
            ));
        }
        if c.split_without_file > 0 {
            notes.push(format!(
                "  {} ids of the split lists have no program file",
                c.split_without_file
            ));
        }
    }
    notes.push(format!(
        "symmetry nodes: {} reflect, {} translate; groups left as separate parts: {} over sub-program cuboids whose copies' parts do not match the generator's (kept as subtrees), {} with copies off their instances, {} sharing a cuboid with an earlier group, {} not representable",
        hstats.reflect_nodes,
        hstats.translate_nodes,
        hstats.subprogram_groups,
        hstats.mismatched,
        hstats.overlapping,
        hstats.invalid
    ));
    notes.extend(summary.lines());
    Ok(ImportReport { index, notes })
}
