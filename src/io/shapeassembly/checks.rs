//! Checks of the programs' own facts on the executed result: every block's declared bbox holds
//! its cuboids, attached points meet, and copies made by `reflect`/`translate` are the
//! generator's mirrored or moved box. Each program yields [`Checks`]; [`CheckSummary`] adds
//! them up for an import.

use super::exec::{AttachClass, CubeGeom};
use super::world::{cube_obb, ExecBlock};
use std::collections::BTreeMap;

/// Attached points closer than this coincide.
pub const ATTACH_TOL: f64 = 1e-4;
/// A copy within this corner distance of its symmetry instance is that instance.
pub const SYMMETRY_TOL: f64 = 1e-6;
/// A cuboid reaching further than this outside its block's bbox (block frame) violates it.
/// Programs give numbers to 3 decimals, so boxes that fit may still poke out by ~1e-3.
pub const BBOX_TOL: f64 = 2e-3;
/// Excess levels the summary counts blocks over.
pub const EXCESS_LEVELS: [f64; 4] = [1e-4, BBOX_TOL, 1e-2, 5e-2];

/// One `reflect`/`translate` group: its kind, whether the generator is a leaf cuboid (not a
/// sub-program) and how far the copies are from the generator's instances.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SymCheck {
    /// `"reflect"` or `"translate"`.
    pub kind: &'static str,
    /// Whether the generator is a leaf cuboid rather than one refined by a sub-program.
    pub leaf: bool,
    /// Largest corner distance between a copy and its instance of the generator, in world units
    /// (infinite when the number of copies does not fit the symmetry).
    pub error: f64,
}

/// Facts measured on one executed program.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Checks {
    /// Per executed block: how far its cuboids reach outside its declared bbox, in the block
    /// frame (0 when inside), and that bbox's diagonal.
    pub bbox_excess: Vec<(f64, f64)>,
    /// Per sub-program block: how far its world cuboids reach outside the cuboid it refines.
    pub placed_excess: Vec<f64>,
    /// Final distance between the two points of every attachment, by how it was satisfied.
    pub attach_gaps: Vec<(AttachClass, f64)>,
    /// One entry per `reflect`/`translate` group, in execution order.
    pub symmetry: Vec<SymCheck>,
    /// Cuboids whose scaling turned a dimension negative (kept, with that axis reversed).
    pub negative_dims: usize,
}

/// How far corners of `cubes` reach outside `bbox` (along its axes), 0 when all are inside.
pub fn excess<'a>(bbox: &CubeGeom, cubes: impl IntoIterator<Item = &'a CubeGeom>) -> f64 {
    let half = bbox.dims.abs() * 0.5;
    let mut worst: f64 = 0.0;
    for c in cubes {
        for p in c.corners() {
            let d = p - bbox.pos;
            for k in 0..3 {
                worst = worst.max(bbox.axes[k].dot(&d).abs() - half[k]);
            }
        }
    }
    worst
}

impl Checks {
    pub(crate) fn record_block<'a>(
        &mut self,
        bbox: &CubeGeom,
        cubes: impl IntoIterator<Item = &'a CubeGeom>,
    ) {
        self.bbox_excess.push((excess(bbox, cubes), bbox.dims.norm()));
    }

    /// Attachments whose points are apart at the end of their block.
    pub fn attach_violations(&self, class: AttachClass) -> usize {
        self.attach_gaps
            .iter()
            .filter(|(c, g)| *c == class && *g > ATTACH_TOL)
            .count()
    }
}

/// Measures how each sub-program's world cuboids sit in the cuboid they refine.
pub(crate) fn record_world(checks: &mut Checks, blocks: &[ExecBlock]) {
    for b in blocks.iter().filter(|b| b.parent.is_some()) {
        let geoms: Vec<CubeGeom> = b
            .items
            .iter()
            .map(|i| CubeGeom {
                dims: i.obb.lengths,
                pos: i.obb.center,
                axes: i.obb.axes,
            })
            .collect();
        let place = cube_obb(&b.placement).ok().map(|o| CubeGeom {
            dims: o.lengths,
            pos: o.center,
            axes: o.axes,
        });
        if let Some(place) = place {
            checks.placed_excess.push(excess(&place, &geoms));
        }
    }
}

#[derive(Debug, Clone, Copy, Default)]
struct Tally {
    n: usize,
    bad: usize,
    max: f64,
}

impl Tally {
    fn add(&mut self, v: f64, tol: f64) {
        self.n += 1;
        if v > tol {
            self.bad += 1;
        }
        if v > self.max || v.is_nan() {
            self.max = v;
        }
    }
}

/// Check results added up over many programs.
#[derive(Debug, Clone, Default)]
pub struct CheckSummary {
    programs: usize,
    blocks: Tally,
    /// Blocks whose excess is over each of [`EXCESS_LEVELS`].
    blocks_over: [usize; 4],
    /// Blocks whose excess is over 1% of their bbox diagonal.
    blocks_over_1pct: usize,
    placed: Tally,
    attach: BTreeMap<AttachClass, Tally>,
    symmetry: BTreeMap<(&'static str, bool), Tally>,
    negative_dims: usize,
}

impl CheckSummary {
    /// Adds the checks of one more program.
    pub fn add(&mut self, c: &Checks) {
        self.programs += 1;
        for &(e, diag) in &c.bbox_excess {
            self.blocks.add(e, BBOX_TOL);
            for (n, level) in self.blocks_over.iter_mut().zip(EXCESS_LEVELS) {
                if e > level {
                    *n += 1;
                }
            }
            if e > 0.01 * diag {
                self.blocks_over_1pct += 1;
            }
        }
        for &e in &c.placed_excess {
            self.placed.add(e, BBOX_TOL);
        }
        for &(class, g) in &c.attach_gaps {
            self.attach.entry(class).or_default().add(g, ATTACH_TOL);
        }
        for s in &c.symmetry {
            self.symmetry
                .entry((s.kind, s.leaf))
                .or_default()
                .add(s.error, SYMMETRY_TOL);
        }
        self.negative_dims += c.negative_dims;
    }

    /// Blocks whose cuboids leave the declared bbox by more than [`BBOX_TOL`], of all blocks.
    pub fn bbox_violations(&self) -> (usize, usize) {
        (self.blocks.bad, self.blocks.n)
    }

    /// Lines for the import summary.
    pub fn lines(&self) -> Vec<String> {
        let mut out = vec![format!(
            "checks over {} programs, {} executed blocks:",
            self.programs, self.blocks.n
        )];
        let over: Vec<String> = EXCESS_LEVELS
            .iter()
            .zip(self.blocks_over)
            .map(|(l, n)| format!("{n} by more than {l}"))
            .collect();
        out.push(format!(
            "  declared bbox holds its cuboids: {} ({} by more than 1% of the bbox diagonal); worst by {:.4}",
            over.join(", "),
            self.blocks_over_1pct,
            self.blocks.max
        ));
        out.push(format!(
            "  sub-program cuboids inside the cuboid they refine (world): {} of {} blocks leave it by more than {BBOX_TOL}, worst by {:.4}",
            self.placed.bad, self.placed.n, self.placed.max
        ));
        for (class, t) in &self.attach {
            let why = match class {
                AttachClass::Aligned => {
                    " (by design: an aligned cuboid attached again only grows towards a detached target)"
                }
                _ => " (the cuboid or its target was moved by a later statement)",
            };
            out.push(format!(
                "  attachments ({class:?}): {} of {} end with points more than {ATTACH_TOL} apart{why}, worst {:.4}",
                t.bad, t.n, t.max
            ));
        }
        for ((kind, leaf), t) in &self.symmetry {
            out.push(format!(
                "  {kind} copies of {}: {} of {} groups differ from the generator's instances by more than {SYMMETRY_TOL}, worst {:.3e}",
                if *leaf { "leaf cuboids" } else { "sub-program cuboids" },
                t.bad,
                t.n,
                t.max
            ));
        }
        if self.negative_dims > 0 {
            out.push(format!(
                "  {} cuboids were scaled to a negative dimension (kept with that axis reversed)",
                self.negative_dims
            ));
        }
        out
    }
}
