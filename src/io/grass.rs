//! Importer for the GRASS chairs (Li et al. 2017): three MAT-files holding every shape's boxes,
//! post-order op list and symmetry vectors, concatenated and zero/-1 padded.
//!
//! Decoding is the GRASS stack machine: a leaf op pushes the next box, an adjacency op pops two
//! nodes (the first popped is `left`, as GRASS's `grassdata.py` does), a symmetry op pops its
//! generator and takes the next symmetry vector. A `-1` op ends a shape.
//!
//! Policy: the three files disagreeing in size is fatal (nothing can be trusted); a single
//! malformed shape is skipped and listed in `index.skipped` with the error naming the file, the
//! shape and the op/box/symmetry slot; exact duplicates (same ops, boxes and symmetry vectors)
//! keep the first and list the others as skipped. The split hashes each shape's content, so it
//! does not depend on file order.
//!
//! Three things in the published data are read the way GRASS's own code reads them, and each
//! is counted in the import notes: box axes far from unit length are normalised; translations
//! whose end point is not a whole number of steps away are rounded, and one that rounds to zero
//! steps leaves its generator alone (no symmetry node); a box of zero volume (a zero length,
//! which GRASS could not draw) is left out of the shape.

use super::dataset::{split_for, DatasetWriter, Split};
use super::mat::{MatFile, MatMatrix};
use super::{ImportOptions, ImportReport};
use crate::error::{Error, Result};
use crate::geom::obb::{AXIS_TOLERANCE, MIN_LENGTH};
use crate::geom::symmetry::GRASS_TRANSLATE;
use crate::geom::{Obb, Symmetry, Vec3};
use crate::structure::{Hierarchy, Node, Part, Provenance, Shape};
use rayon::prelude::*;
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

/// File of a GRASS folder holding the box matrix.
pub const BOX_FILE: &str = "box_data.mat";
/// File of a GRASS folder holding the op matrix.
pub const OP_FILE: &str = "op_data.mat";
/// File of a GRASS folder holding the symmetry matrix.
pub const SYM_FILE: &str = "sym_data.mat";
/// Name of the box matrix variable in [`BOX_FILE`].
pub const BOX_VAR: &str = "boxes";
/// Name of the op matrix variable in [`OP_FILE`].
pub const OP_VAR: &str = "ops";
/// Name of the symmetry matrix variable in [`SYM_FILE`].
pub const SYM_VAR: &str = "syms";
/// Category of every GRASS shape (the data holds only chairs).
pub const CATEGORY: &str = "chair";

/// Numbers per box and per symmetry vector.
pub const BOX_PARAMS: usize = 12;
/// Numbers per symmetry vector (rows of the symmetry matrix).
pub const SYM_PARAMS: usize = 8;

const OP_LEAF: f64 = 0.0;
const OP_ADJ: f64 = 1.0;
const OP_SYM: f64 = 2.0;
const OP_PAD: f64 = -1.0;

/// The three matrices of a GRASS data folder, checked to agree on the number of shapes.
#[derive(Debug, Clone)]
pub struct GrassData {
    /// The folder the files were read from; errors name files in it.
    pub dir: PathBuf,
    boxes: MatMatrix,
    ops: MatMatrix,
    syms: MatMatrix,
    /// Number of shapes (columns of the op matrix).
    pub shapes: usize,
    /// Box columns per shape (30 in the published data).
    pub box_slots: usize,
    /// Symmetry columns per shape (10 in the published data).
    pub sym_slots: usize,
}

/// What decoding one symmetry vector gave.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SymmetryInfo {
    /// Symmetry slot of the shape.
    pub slot: usize,
    /// `None` for a translation of zero steps (no copy), which is left out of the hierarchy:
    /// its generator takes the symmetry node's place, as GRASS's own decoder renders it.
    pub symmetry: Option<Symmetry>,
    /// Translations only: |end - generator center| / |displacement| before rounding to the
    /// number of steps. Far from an integer means the reference point is wrong.
    pub raw_steps: Option<f64>,
}

/// One decoded shape and the symmetry vectors it used.
#[derive(Debug, Clone)]
pub struct DecodedShape {
    /// Column of the shape in the op matrix (0-based).
    pub index: usize,
    /// The shape, with id [`shape_id`]`(index)`, category [`CATEGORY`] and its hierarchy.
    pub shape: Shape,
    /// One entry per symmetry op, in op order.
    pub symmetries: Vec<SymmetryInfo>,
    /// Source slots of zero-volume boxes left out of the shape.
    pub dropped_boxes: Vec<usize>,
    /// Boxes whose axes were further than `AXIS_TOLERANCE` from unit length and were
    /// normalised (GRASS stores many such; its own code normalises them too).
    pub renormalised_boxes: usize,
}

/// The shape id of the shape at `index` in the files.
pub fn shape_id(index: usize) -> String {
    format!("grass-{index:04}")
}

impl GrassData {
    /// Reads the three files of a GRASS folder (in parallel: decompression dominates).
    pub fn read(dir: impl AsRef<Path>) -> Result<Self> {
        let dir = dir.as_ref();
        if !dir.is_dir() {
            return Err(Error::invalid(
                dir.display().to_string(),
                format!("expected a folder holding {BOX_FILE}, {OP_FILE} and {SYM_FILE}"),
            ));
        }
        let var = |file: &str, name: &str| -> Result<MatMatrix> { MatFile::read(dir.join(file))?.take(name) };
        let ((boxes, ops), syms) = rayon::join(
            || rayon::join(|| var(BOX_FILE, BOX_VAR), || var(OP_FILE, OP_VAR)),
            || var(SYM_FILE, SYM_VAR),
        );
        Self::from_matrices(dir, boxes?, ops?, syms?)
    }

    /// Checks that the matrices fit together: 12-row boxes, 8-row symmetries, and the same
    /// number of shapes in all three.
    pub fn from_matrices(
        dir: impl AsRef<Path>,
        boxes: MatMatrix,
        ops: MatMatrix,
        syms: MatMatrix,
    ) -> Result<Self> {
        let dir = dir.as_ref().to_path_buf();
        let size_err = |file: &str, m: &MatMatrix, message: String| {
            Error::parse(
                dir.join(file),
                format!("variable `{}` ({} x {})", m.name, m.rows, m.cols),
                message,
            )
        };
        if boxes.rows != BOX_PARAMS {
            return Err(size_err(
                BOX_FILE,
                &boxes,
                format!("has {} rows, a box has {BOX_PARAMS} parameters", boxes.rows),
            ));
        }
        if syms.rows != SYM_PARAMS {
            return Err(size_err(
                SYM_FILE,
                &syms,
                format!("has {} rows, a symmetry has {SYM_PARAMS} parameters", syms.rows),
            ));
        }
        let shapes = ops.cols;
        if shapes == 0 || ops.rows == 0 {
            return Err(size_err(OP_FILE, &ops, "holds no shapes".into()));
        }
        let slots = |file: &str, m: &MatMatrix| -> Result<usize> {
            if !m.cols.is_multiple_of(shapes) || m.cols == 0 {
                return Err(size_err(
                    file,
                    m,
                    format!(
                        "{} columns do not split into the {shapes} shapes of {OP_FILE}: the files do not belong together",
                        m.cols
                    ),
                ));
            }
            Ok(m.cols / shapes)
        };
        let box_slots = slots(BOX_FILE, &boxes)?;
        let sym_slots = slots(SYM_FILE, &syms)?;
        Ok(GrassData {
            dir,
            boxes,
            ops,
            syms,
            shapes,
            box_slots,
            sym_slots,
        })
    }

    /// The op column of a shape (padding included).
    pub fn ops_of(&self, shape: usize) -> &[f64] {
        self.ops.column(shape).unwrap_or(&[])
    }

    fn box_column(&self, shape: usize, slot: usize) -> usize {
        shape * self.box_slots + slot
    }

    fn sym_column(&self, shape: usize, slot: usize) -> usize {
        shape * self.sym_slots + slot
    }

    /// The 12 numbers of box `slot` of a shape.
    pub fn box_params(&self, shape: usize, slot: usize) -> [f64; BOX_PARAMS] {
        let mut p = [0.0; BOX_PARAMS];
        if let Some(c) = self.boxes.column(self.box_column(shape, slot)) {
            p.copy_from_slice(c);
        }
        p
    }

    /// The 8 numbers of symmetry vector `slot` of a shape.
    pub fn sym_params(&self, shape: usize, slot: usize) -> [f64; SYM_PARAMS] {
        let mut p = [0.0; SYM_PARAMS];
        if let Some(c) = self.syms.column(self.sym_column(shape, slot)) {
            p.copy_from_slice(c);
        }
        p
    }

    /// The bytes of what a shape uses: its ops up to the padding, then as many boxes as it
    /// has leaf ops and as many symmetry vectors as symmetry ops. For a shape that decodes
    /// (so its padding is clean) equal keys mean exact duplicates; the split hashes it so that
    /// it does not depend on the order of shapes in the files.
    pub fn content_key(&self, shape: usize) -> Vec<u8> {
        let ops = self.ops_of(shape);
        let ops = &ops[..ops.iter().position(|&o| o == OP_PAD).unwrap_or(ops.len())];
        let leaves = ops.iter().filter(|&&o| o == OP_LEAF).count().min(self.box_slots);
        let syms = ops.iter().filter(|&&o| o == OP_SYM).count().min(self.sym_slots);
        let b = self.box_column(shape, 0) * BOX_PARAMS;
        let s = self.sym_column(shape, 0) * SYM_PARAMS;
        let parts = [
            ops,
            self.boxes.data.get(b..b + leaves * BOX_PARAMS).unwrap_or(&[]),
            self.syms.data.get(s..s + syms * SYM_PARAMS).unwrap_or(&[]),
        ];
        let mut key = Vec::with_capacity(parts.iter().map(|p| p.len() * 8).sum());
        for v in parts.iter().flat_map(|p| p.iter()) {
            key.extend_from_slice(&v.to_le_bytes());
        }
        key
    }

    fn op_err(&self, shape: usize, op: usize, message: impl Into<String>) -> Error {
        Error::parse(
            self.dir.join(OP_FILE),
            format!("shape {shape} (column {shape}), op {op}"),
            message,
        )
    }

    fn box_err(&self, shape: usize, slot: usize, message: impl Into<String>) -> Error {
        Error::parse(
            self.dir.join(BOX_FILE),
            format!(
                "shape {shape}, box {slot} (column {})",
                self.box_column(shape, slot)
            ),
            message,
        )
    }

    fn sym_err(&self, shape: usize, slot: usize, message: impl Into<String>) -> Error {
        Error::parse(
            self.dir.join(SYM_FILE),
            format!(
                "shape {shape}, symmetry {slot} (column {})",
                self.sym_column(shape, slot)
            ),
            message,
        )
    }

    /// Decodes shape `index` (0-based column of the op matrix).
    ///
    /// Parts are the leaf boxes in the order the ops consume them; `provenance.part` is the
    /// box's slot in the source. A box of zero volume (finite, one length zero: GRASS has 20,
    /// flat slivers with no second axis) is not a part: it is left out of the tree, its
    /// adjacency node replaced by the sibling, and listed in [`DecodedShape::dropped_boxes`].
    pub fn decode(&self, index: usize) -> Result<DecodedShape> {
        if index >= self.shapes {
            return Err(Error::invalid(
                format!("shape {index}"),
                format!("the files hold {} shapes", self.shapes),
            ));
        }
        let id = shape_id(index);
        let ops = self.ops_of(index);
        let mut h = Hierarchy {
            root: 0,
            nodes: Vec::new(),
        };
        // `None` stands for a subtree of dropped boxes only.
        let mut stack: Vec<Option<usize>> = Vec::new();
        let mut parts: Vec<Part> = Vec::new();
        let mut next_box = 0;
        let mut next_sym = 0;
        let mut symmetries = Vec::new();
        let mut dropped_boxes = Vec::new();
        let mut renormalised_boxes = 0;
        let mut end = ops.len();
        for (r, &op) in ops.iter().enumerate() {
            if op == OP_PAD {
                end = r;
                break;
            } else if op == OP_LEAF {
                let slot = next_box;
                if slot == self.box_slots {
                    return Err(self.op_err(
                        index,
                        r,
                        format!(
                            "a leaf needs box {slot}, but a shape has {} box slots",
                            self.box_slots
                        ),
                    ));
                }
                next_box += 1;
                let p = self.box_params(index, slot);
                if p.iter().all(|&v| v == 0.0) {
                    return Err(self.box_err(
                        index,
                        slot,
                        format!("leaf op {r} takes this box, but it is zero padding (too few boxes)"),
                    ));
                }
                if is_flat(&p) {
                    dropped_boxes.push(slot);
                    stack.push(None);
                    continue;
                }
                let (obb, renormalised) =
                    grass_box(&p).map_err(|e| self.box_err(index, slot, message_of(e)))?;
                renormalised_boxes += renormalised as usize;
                let part = parts.len();
                parts.push(Part {
                    obb,
                    label: None,
                    mesh: None,
                    provenance: Some(Provenance {
                        shape: id.clone(),
                        part: slot,
                    }),
                });
                stack.push(Some(h.push(Node::Leaf { part })));
            } else if op == OP_ADJ {
                if stack.len() < 2 {
                    return Err(self.op_err(
                        index,
                        r,
                        format!("adjacency needs two nodes, the stack holds {}", stack.len()),
                    ));
                }
                let first = stack.pop().flatten();
                let second = stack.pop().flatten();
                stack.push(match (first, second) {
                    (Some(left), Some(right)) => Some(h.push(Node::Adj { left, right })),
                    (one, other) => one.or(other),
                });
            } else if op == OP_SYM {
                let Some(child) = stack.pop() else {
                    return Err(self.op_err(index, r, "symmetry needs a generator, the stack is empty"));
                };
                let slot = next_sym;
                if slot == self.sym_slots {
                    return Err(self.op_err(
                        index,
                        r,
                        format!(
                            "a symmetry op needs vector {slot}, but a shape has {} symmetry slots",
                            self.sym_slots
                        ),
                    ));
                }
                next_sym += 1;
                let p = self.sym_params(index, slot);
                if p.iter().all(|&v| v == 0.0) {
                    return Err(self.sym_err(
                        index,
                        slot,
                        format!(
                            "symmetry op {r} takes this vector, but it is zero padding (too few symmetries)"
                        ),
                    ));
                }
                let Some(child) = child else {
                    // The generator was dropped, so the group has nothing to repeat.
                    stack.push(None);
                    continue;
                };
                let center = generator_center(&h, child, &parts);
                let raw_steps = ((p[0] - GRASS_TRANSLATE).abs() < 0.15).then(|| {
                    let end = Vec3::new(p[4], p[5], p[6]);
                    (end - center).norm() / Vec3::new(p[1], p[2], p[3]).norm()
                });
                if raw_steps.is_some_and(|r| r.round() == 0.0) {
                    // GRASS's decoder makes round(steps) copies: none here, so the group is
                    // just its generator.
                    symmetries.push(SymmetryInfo {
                        slot,
                        symmetry: None,
                        raw_steps,
                    });
                    stack.push(Some(child));
                    continue;
                }
                let symmetry = Symmetry::from_grass(&p, &center)
                    .map_err(|e| self.sym_err(index, slot, message_of(e)))?;
                symmetries.push(SymmetryInfo {
                    slot,
                    symmetry: Some(symmetry),
                    raw_steps,
                });
                stack.push(Some(h.push(Node::Sym {
                    child,
                    symmetry,
                    copies: vec![],
                })));
            } else {
                return Err(self.op_err(
                    index,
                    r,
                    format!("op {op} is not 0 (leaf), 1 (adjacency), 2 (symmetry) or -1 (padding)"),
                ));
            }
        }
        if let Some(k) = ops[end..].iter().position(|&o| o != OP_PAD) {
            return Err(self.op_err(
                index,
                end + k,
                format!(
                    "op {} follows the padding that ended the shape at op {end}",
                    ops[end + k]
                ),
            ));
        }
        h.root = match stack[..] {
            [Some(root)] => root,
            [None] => return Err(self.box_err(index, 0, "every box of the shape has zero volume")),
            [] => return Err(self.op_err(index, 0, "the shape has no ops")),
            _ => {
                return Err(self.op_err(
                    index,
                    end,
                    format!(
                        "the ops end with {} nodes on the stack, not one root",
                        stack.len()
                    ),
                ))
            }
        };
        if let Some(slot) =
            (next_box..self.box_slots).find(|&b| self.box_params(index, b).iter().any(|&v| v != 0.0))
        {
            return Err(self.box_err(
                index,
                slot,
                format!("box is not zero padding but the ops have only {next_box} leaves"),
            ));
        }
        if let Some(slot) =
            (next_sym..self.sym_slots).find(|&s| self.sym_params(index, s).iter().any(|&v| v != 0.0))
        {
            return Err(self.sym_err(
                index,
                slot,
                format!("vector is not zero padding but the ops have only {next_sym} symmetry nodes"),
            ));
        }
        let shape = Shape {
            id,
            category: Some(CATEGORY.into()),
            parts,
            hierarchy: Some(h),
        };
        shape
            .validate()
            .map_err(|e| self.op_err(index, end, message_of(e)))?;
        Ok(DecodedShape {
            index,
            shape,
            symmetries,
            dropped_boxes,
            renormalised_boxes,
        })
    }
}

/// A finite box with a zero length (and no negative one): it has no volume, so it is no part.
fn is_flat(p: &[f64; BOX_PARAMS]) -> bool {
    p.iter().all(|v| v.is_finite())
        && p[3..6].iter().all(|&l| l >= 0.0)
        && p[3..6].iter().any(|&l| l < MIN_LENGTH)
}

/// Shortest axis vector taken as a direction; GRASS's shortest real one is about 0.82 long.
pub const MIN_AXIS_NORM: f64 = 0.5;

/// Decodes a GRASS box, normalising its axes first (many GRASS boxes have axes of length
/// 0.82..1, which GRASS's own code normalises before use). Says whether an axis was off by more
/// than `AXIS_TOLERANCE`. Zero lengths, zero axes and non-orthogonal axes stay errors.
pub fn grass_box(p: &[f64; BOX_PARAMS]) -> Result<(Obb, bool)> {
    let mut q = *p;
    let mut off = false;
    for (k, name) in [(6, "axis 1"), (9, "axis 2")] {
        let n = Vec3::new(q[k], q[k + 1], q[k + 2]).norm();
        if n.is_nan() || n < MIN_AXIS_NORM {
            // Prefer the plain box error (NaN, zero lengths) when there is one.
            return Err(Obb::from_params(p).err().unwrap_or_else(|| {
                Error::invalid("box", format!("{name} has length {n}: not a direction"))
            }));
        }
        off |= (n - 1.0).abs() > AXIS_TOLERANCE;
        for v in &mut q[k..k + 3] {
            *v /= n;
        }
    }
    Ok((Obb::from_params(&q)?, off))
}

/// Reference point of a translation: the center of the generator's first (left-most) leaf box,
/// the box GRASS's decoder measures from. Every translation generator in the GRASS chairs is a
/// single box, so no other choice (lowest part, mean of leaf centers) differs on this data.
/// Even so, most stored translations are not a whole number of steps from it (the data's
/// augmented variants moved boxes without updating their symmetry); like GRASS we round.
fn generator_center(h: &Hierarchy, child: usize, parts: &[Part]) -> Vec3 {
    h.leaf_parts(child)
        .first()
        .and_then(|&p| parts.get(p))
        .map_or_else(Vec3::zeros, |p| p.obb.center)
}

/// The message of an error without its context prefix (the caller adds a better place).
fn message_of(e: Error) -> String {
    match e {
        Error::Invalid { message, .. } => message,
        Error::Parse { place, message, .. } => format!("{place}: {message}"),
        other => other.to_string(),
    }
}

/// Symmetry vectors by type, and how close translation step counts were to integers.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SymmetryStats {
    /// Reflection symmetry vectors.
    pub reflect: usize,
    /// Rotation symmetry vectors.
    pub rotate: usize,
    /// Translations, including those of zero steps.
    pub translate: usize,
    /// (shape index, raw steps) of translations that round to zero steps, left out of their
    /// hierarchy.
    pub zero_step: Vec<(usize, f64)>,
    /// Largest |raw steps - round(raw steps)| over the translations that were kept.
    pub max_step_deviation: f64,
    /// (shape index, raw steps) of kept translations more than [`STEP_TOLERANCE`] from an
    /// integer.
    pub non_integer: Vec<(usize, f64)>,
    /// Boxes whose axes had to be normalised.
    pub renormalised_boxes: usize,
    /// Shapes that had zero-volume boxes left out.
    pub with_dropped_boxes: Vec<usize>,
    /// Rotations by instance count.
    pub rotate_counts: BTreeMap<u32, usize>,
    /// Kept translations by instance count.
    pub translate_counts: BTreeMap<u32, usize>,
}

/// How far from a whole number a translation's step count may be before it is reported.
pub const STEP_TOLERANCE: f64 = 0.05;

impl SymmetryStats {
    /// Tallies the symmetries, step deviations and repaired boxes of decoded shapes.
    pub fn of<'a>(shapes: impl IntoIterator<Item = &'a DecodedShape>) -> Self {
        let mut s = SymmetryStats::default();
        for d in shapes {
            s.renormalised_boxes += d.renormalised_boxes;
            if !d.dropped_boxes.is_empty() {
                s.with_dropped_boxes.push(d.index);
            }
            for info in &d.symmetries {
                match info.symmetry {
                    Some(Symmetry::Reflect { .. }) => s.reflect += 1,
                    Some(Symmetry::Rotate { count, .. }) => {
                        s.rotate += 1;
                        *s.rotate_counts.entry(count).or_default() += 1;
                    }
                    Some(Symmetry::Translate { count, .. }) => {
                        s.translate += 1;
                        *s.translate_counts.entry(count).or_default() += 1;
                    }
                    None => s.translate += 1,
                }
                if let Some(r) = info.raw_steps {
                    if info.symmetry.is_none() {
                        s.zero_step.push((d.index, r));
                        continue;
                    }
                    let dev = (r - r.round()).abs();
                    s.max_step_deviation = s.max_step_deviation.max(dev);
                    if dev > STEP_TOLERANCE {
                        s.non_integer.push((d.index, r));
                    }
                }
            }
        }
        s
    }
}

/// Everything decoded from a folder, before writing: shapes to keep (file order), and the
/// shapes left out with the reason.
#[derive(Debug, Clone)]
pub struct Decoded {
    /// Shapes to write with their split, in file order.
    pub kept: Vec<(DecodedShape, Split)>,
    /// (shape index, reason): malformed shapes and duplicates, in file order.
    pub skipped: Vec<(usize, String)>,
    /// (duplicate index, index of the shape it repeats).
    pub duplicates: Vec<(usize, usize)>,
    /// Symmetry census of the kept shapes.
    pub stats: SymmetryStats,
}

/// Decodes every shape, drops exact duplicates (keeping the first) and assigns splits by
/// content. Fails only when no shape decodes.
pub fn decode_all(data: &GrassData, opts: &ImportOptions) -> Result<Decoded> {
    let results: Vec<Result<(DecodedShape, Vec<u8>)>> = (0..data.shapes)
        .into_par_iter()
        .map(|i| data.decode(i).map(|d| (d, data.content_key(i))))
        .collect();
    let mut first_with_key: HashMap<Vec<u8>, usize> = HashMap::with_capacity(results.len());
    let mut kept = Vec::with_capacity(results.len());
    let mut skipped = Vec::new();
    let mut duplicates = Vec::new();
    for (i, res) in results.into_iter().enumerate() {
        let (d, key) = match res {
            Ok(ok) => ok,
            Err(e) => {
                skipped.push((i, e.to_string()));
                continue;
            }
        };
        let split = split_for(&key, opts.seed, opts.test_fraction);
        if let Some(&orig) = first_with_key.get(&key) {
            duplicates.push((i, orig));
            skipped.push((
                i,
                format!(
                    "exact duplicate of shape {orig} ({}): same ops, boxes and symmetry vectors",
                    shape_id(orig)
                ),
            ));
            continue;
        }
        first_with_key.insert(key, i);
        kept.push((d, split));
    }
    if kept.is_empty() {
        let first = skipped.first().map(|(_, r)| r.as_str()).unwrap_or("");
        return Err(Error::invalid(
            data.dir.display().to_string(),
            format!(
                "none of the {} shapes could be decoded; the first error: {first}",
                data.shapes
            ),
        ));
    }
    let stats = SymmetryStats::of(kept.iter().map(|(d, _)| d));
    Ok(Decoded {
        kept,
        skipped,
        duplicates,
        stats,
    })
}

/// Imports a GRASS folder (`box_data.mat`, `op_data.mat`, `sym_data.mat`) into a dataset
/// folder `out`. Everything is read and decoded before anything is written.
pub fn import(input: &Path, out: &Path, opts: &ImportOptions) -> Result<ImportReport> {
    if let Some(c) = &opts.category {
        if c != CATEGORY {
            return Err(Error::invalid(
                input.display().to_string(),
                format!("the GRASS data holds only {CATEGORY}s, not {c:?}"),
            ));
        }
    }
    let data = GrassData::read(input)?;
    let decoded = decode_all(&data, opts)?;
    let rule = format!(
        "hash of each shape's stored ops, boxes and symmetry vectors (seed {}), test fraction {}",
        opts.seed, opts.test_fraction
    );
    let mut writer =
        DatasetWriter::create(out, "grass", &input.display().to_string(), &rule, opts.overwrite)?;
    for (d, split) in &decoded.kept {
        writer.add(&d.shape, *split)?;
    }
    for (i, reason) in &decoded.skipped {
        writer.skip(format!("shape {i} ({})", shape_id(*i)), reason);
    }
    let index = writer.finish()?;
    Ok(ImportReport {
        index,
        notes: notes(&decoded),
    })
}

/// Lines for the user: what was dropped or repaired, and the symmetry census.
fn notes(d: &Decoded) -> Vec<String> {
    let mut notes = Vec::new();
    for &(dup, orig) in &d.duplicates {
        notes.push(format!(
            "dropped shape {dup} ({}): exact duplicate of shape {orig} ({})",
            shape_id(dup),
            shape_id(orig)
        ));
    }
    let dup: Vec<usize> = d.duplicates.iter().map(|&(i, _)| i).collect();
    for (i, reason) in d.skipped.iter().filter(|(i, _)| !dup.contains(i)) {
        notes.push(format!("skipped shape {i}: {reason}"));
    }
    let s = &d.stats;
    let by_count = |m: &BTreeMap<u32, usize>| {
        m.iter()
            .map(|(c, n)| format!("{n} x{c}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    notes.push(format!(
        "symmetries: {} reflect, {} rotate ({}), {} translate (kept: {})",
        s.reflect,
        s.rotate,
        by_count(&s.rotate_counts),
        s.translate,
        by_count(&s.translate_counts)
    ));
    if s.renormalised_boxes > 0 {
        notes.push(format!(
            "{} boxes had axes far from unit length (as GRASS stores them) and were normalised",
            s.renormalised_boxes
        ));
    }
    if !s.with_dropped_boxes.is_empty() {
        notes.push(format!(
            "{} shapes had a box of zero volume (a zero length), left out of the shape: {}",
            s.with_dropped_boxes.len(),
            ranges(&s.with_dropped_boxes)
        ));
    }
    if s.translate > 0 {
        let whole = s.translate - s.non_integer.len() - s.zero_step.len();
        notes.push(format!(
            "translations: {whole} span a whole number of steps (to {STEP_TOLERANCE}), {} do not \
             (worst {:.2} off; rounded, as GRASS does), {} round to zero steps (no copy; the \
             generator stands alone, as GRASS renders it)",
            s.non_integer.len(),
            s.max_step_deviation,
            s.zero_step.len()
        ));
    }
    notes
}

/// Shape indices as compact ranges: `3, 7-9, 12`.
fn ranges(ids: &[usize]) -> String {
    let mut out: Vec<String> = Vec::new();
    let mut i = 0;
    while i < ids.len() {
        let mut j = i;
        while j + 1 < ids.len() && ids[j + 1] == ids[j] + 1 {
            j += 1;
        }
        out.push(if i == j {
            ids[i].to_string()
        } else {
            format!("{}-{}", ids[i], ids[j])
        });
        i = j + 1;
    }
    out.join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const OPS: usize = 8;
    const BOXES: usize = 4;
    const SYMS: usize = 2;

    struct Src {
        ops: Vec<f64>,
        boxes: Vec<[f64; 12]>,
        syms: Vec<[f64; 8]>,
    }

    fn matrix(name: &str, rows: usize, cols: Vec<Vec<f64>>) -> MatMatrix {
        let n = cols.len();
        let data: Vec<f64> = cols.into_iter().flatten().collect();
        assert_eq!(data.len(), rows * n);
        MatMatrix {
            name: name.into(),
            class: "double",
            dims: vec![rows, n],
            rows,
            cols: n,
            data,
        }
    }

    fn data(shapes: &[Src]) -> GrassData {
        let pad = |v: &[f64], n: usize, with: f64| {
            let mut v = v.to_vec();
            v.resize(n, with);
            v
        };
        let ops = shapes.iter().map(|s| pad(&s.ops, OPS, OP_PAD)).collect();
        let mut boxes = vec![];
        let mut syms = vec![];
        for s in shapes {
            for b in 0..BOXES {
                boxes.push(s.boxes.get(b).map_or(vec![0.0; 12], |p| p.to_vec()));
            }
            for k in 0..SYMS {
                syms.push(s.syms.get(k).map_or(vec![0.0; 8], |p| p.to_vec()));
            }
        }
        GrassData::from_matrices(
            "mem",
            matrix("boxes", 12, boxes),
            matrix("ops", OPS, ops),
            matrix("syms", 8, syms),
        )
        .unwrap()
    }

    fn bx(x: f64, y: f64) -> [f64; 12] {
        [x, y, 0.0, 0.1, 0.4, 0.1, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]
    }

    fn reflect_x() -> [f64; 8] {
        [1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    }

    /// Seat + leg reflected in x, as ops: leaf, leaf, sym, adj.
    fn chair() -> Src {
        Src {
            ops: vec![0.0, 0.0, 2.0, 1.0],
            boxes: vec![bx(0.0, 0.5), bx(0.4, 0.0)],
            syms: vec![reflect_x()],
        }
    }

    #[test]
    fn decodes_the_stack_machine_with_grass_child_order() {
        let d = data(&[chair()]);
        let s = d.decode(0).unwrap();
        let h = s.shape.hierarchy.as_ref().unwrap();
        assert_eq!(s.shape.id, "grass-0000");
        assert_eq!(s.shape.category.as_deref(), Some("chair"));
        assert_eq!(s.shape.parts.len(), 2);
        assert_eq!(s.shape.parts[1].obb.center, Vec3::new(0.4, 0.0, 0.0));
        let prov = s.shape.parts[1].provenance.as_ref().unwrap();
        assert_eq!((prov.shape.as_str(), prov.part), ("grass-0000", 1));
        // The first node popped by the adjacency (the symmetry, pushed last) is `left`.
        let Node::Adj { left, right } = h.nodes[h.root] else {
            panic!("root is not an adjacency: {h:?}")
        };
        assert!(matches!(h.nodes[left], Node::Sym { .. }));
        assert_eq!(h.nodes[right], Node::Leaf { part: 0 });
        let placed = s.shape.placed_boxes();
        assert_eq!(placed.len(), 3);
        assert!(placed
            .iter()
            .any(|b| (b.obb.center - Vec3::new(-0.4, 0.0, 0.0)).norm() < 1e-12));
    }

    #[test]
    fn translations_count_steps_from_the_generator_center() {
        let mut s = chair();
        // Leg at x = 0.4, moved by 0.1 per step, last copy at x = 0.7: 3 steps, 4 instances.
        s.syms = vec![[0.0, 0.1, 0.0, 0.0, 0.7, 0.0, 0.0, 0.0]];
        let d = data(&[s]).decode(0).unwrap();
        let info = d.symmetries[0];
        assert!((info.raw_steps.unwrap() - 3.0).abs() < 1e-9);
        assert_eq!(info.symmetry.unwrap().count(), 4);
        assert_eq!(d.shape.placed_boxes().len(), 5);

        // End point on the generator: no copy, so the group is the generator alone.
        let mut s = chair();
        s.syms = vec![[0.0, 0.1, 0.0, 0.0, 0.42, 0.0, 0.0, 0.0]];
        let d = data(&[s]).decode(0).unwrap();
        assert_eq!(d.symmetries[0].symmetry, None);
        let h = d.shape.hierarchy.as_ref().unwrap();
        assert_eq!(h.type_counts(), (2, 1, 0));
        assert_eq!(d.shape.placed_boxes().len(), 2);
        let stats = SymmetryStats::of([&d]);
        assert_eq!((stats.translate, stats.zero_step.len()), (1, 1));
    }

    #[test]
    fn normalises_short_axes_and_drops_flat_boxes() {
        let mut s = chair();
        s.boxes[0][6] = 0.9; // axis 1 of length 0.9
        s.boxes[1] = [0.4, 0.0, 0.0, 0.1, 0.0, 0.1, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let d = data(&[s]).decode(0).unwrap();
        assert_eq!(d.renormalised_boxes, 1);
        assert_eq!(d.shape.parts[0].obb.axes[0], Vec3::x());
        // The flat leg and the symmetry over it are gone; the seat is the root.
        assert_eq!(d.dropped_boxes, vec![1]);
        assert_eq!(d.shape.parts.len(), 1);
        assert_eq!(d.shape.hierarchy.as_ref().unwrap().nodes.len(), 1);
    }

    fn err(s: Src) -> String {
        data(&[chair(), s]).decode(1).unwrap_err().to_string()
    }

    #[test]
    fn malformed_shapes_name_file_shape_and_slot() {
        let with_ops = |ops: &[f64]| Src {
            ops: ops.to_vec(),
            ..chair()
        };
        let cases = [
            (
                with_ops(&[1.0]),
                "op_data.mat: shape 1 (column 1), op 0: adjacency needs two",
            ),
            (with_ops(&[2.0]), "op 0: symmetry needs a generator"),
            (with_ops(&[0.0, 0.0]), "op 2: the ops end with 2 nodes"),
            (with_ops(&[]), "op 0: the shape has no ops"),
            (with_ops(&[0.0, 3.0]), "op 1: op 3 is not 0"),
            (with_ops(&[0.0, -1.0, 0.0]), "op 2: op 0 follows the padding"),
            (
                with_ops(&[0.0, 0.0, 1.0, 0.0, 1.0]),
                "box_data.mat: shape 1, box 2 (column 6): leaf op 3 takes this box, but it is zero padding",
            ),
            (
                Src {
                    ops: vec![0.0, 0.0, 2.0, 2.0, 2.0, 1.0],
                    syms: vec![reflect_x(), reflect_x()],
                    ..chair()
                },
                "op 4: a symmetry op needs vector 2, but a shape has 2",
            ),
            (
                with_ops(&[0.0, 0.0, 2.0, 2.0, 1.0]),
                "sym_data.mat: shape 1, symmetry 1 (column 3): symmetry op 3 takes this vector",
            ),
            (with_ops(&[0.0]), "box 1 (column 5): box is not zero padding"),
            (
                with_ops(&[0.0, 0.0, 1.0]),
                "symmetry 0 (column 2): vector is not zero padding",
            ),
        ];
        for (src, want) in cases {
            let e = err(src);
            assert!(e.contains(want), "{e}\n  does not contain {want}");
        }
        let mut s = chair();
        s.boxes[1][2] = f64::NAN;
        assert!(err(s).contains("box 1 (column 5): a parameter is NaN"));
        let mut s = chair();
        s.boxes[1][9] = 0.6;
        s.boxes[1][10] = 0.8;
        assert!(err(s).contains("not orthogonal"));
        let mut s = chair();
        s.syms[0][0] = 0.5;
        assert!(err(s).contains("symmetry 0 (column 2): unknown symmetry type 0.5"));
        assert!(data(&[chair()]).decode(5).is_err());
    }

    #[test]
    fn files_that_disagree_in_size_are_fatal() {
        let d = data(&[chair(), chair()]);
        let boxes = d.boxes.clone();
        let mut ops = d.ops.clone();
        ops.cols = 3;
        ops.data.extend([OP_PAD; OPS]);
        let e = GrassData::from_matrices("dir", boxes, ops, d.syms.clone())
            .unwrap_err()
            .to_string();
        assert!(e.contains("box_data.mat") && e.contains("3 shapes"), "{e}");
        let mut syms = d.syms.clone();
        syms.rows = 7;
        assert!(GrassData::from_matrices("dir", d.boxes.clone(), d.ops.clone(), syms).is_err());
    }

    #[test]
    fn duplicates_and_bad_shapes_are_skipped_and_split_follows_content() {
        let mut other = chair();
        other.boxes[0] = bx(0.0, 0.6);
        let bad = Src {
            ops: vec![1.0],
            ..chair()
        };
        let opts = ImportOptions {
            test_fraction: 0.5,
            ..ImportOptions::default()
        };
        let d = decode_all(&data(&[chair(), bad, other, chair()]), &opts).unwrap();
        let kept: Vec<usize> = d.kept.iter().map(|(s, _)| s.index).collect();
        assert_eq!(kept, vec![0, 2]);
        assert_eq!(d.duplicates, vec![(3, 0)]);
        assert_eq!(d.skipped.len(), 2);
        assert!(d.skipped[1].1.contains("duplicate of shape 0 (grass-0000)"));
        // The same content gets the same split wherever it sits in the files.
        let again = decode_all(
            &data(&[
                {
                    let mut o = chair();
                    o.boxes[0] = bx(0.0, 0.6);
                    o
                },
                chair(),
            ]),
            &opts,
        )
        .unwrap();
        assert_eq!(again.kept[0].1, d.kept[1].1);
        assert_eq!(again.kept[1].1, d.kept[0].1);
        assert!(decode_all(
            &data(&[Src {
                ops: vec![1.0],
                ..chair()
            }]),
            &opts
        )
        .is_err());
    }

    #[test]
    fn ranges_are_compact() {
        assert_eq!(ranges(&[1, 2, 3, 5, 7, 8]), "1-3, 5, 7-8");
        assert_eq!(ranges(&[]), "");
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]

        /// Random ops, boxes and symmetry vectors decode or give an error, never panic.
        #[test]
        fn random_shapes_never_panic(
            ops in proptest::collection::vec(prop_oneof![Just(-1.0), Just(0.0), Just(1.0), Just(2.0), -3.0..3.0f64], 0..OPS),
            boxes in proptest::collection::vec(proptest::array::uniform12(prop_oneof![Just(0.0), Just(1.0), -1.0..1.0f64]), 0..BOXES),
            syms in proptest::collection::vec(proptest::array::uniform8(prop_oneof![Just(0.0), Just(-1.0), Just(1.0), Just(0.25), -1.0..1.0f64]), 0..SYMS),
        ) {
            let d = data(&[Src { ops, boxes, syms }]);
            if let Ok(s) = d.decode(0) {
                prop_assert!(s.shape.validate().is_ok());
            }
        }
    }
}
