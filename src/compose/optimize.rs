//! The iterative optimisation: hierarchy inference, then local adjustment (with re-synthesis of
//! substructures whose error is too large), until the energy stops falling.

use super::resample::{energy, infer_hierarchy, NodeScorer, ResampleOptions};
use crate::error::{Error, Result};
use crate::geom::metrics::box_error;
use crate::geom::{Obb, Symmetry};
use crate::structure::shape::make_instances_explicit;
use crate::structure::{Hierarchy, Node, NodeId, Part, Provenance, Shape};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

/// Output of one local adjustment pass of the denoising network.
#[derive(Debug, Clone)]
pub struct Adjustment {
    /// New box of every part reached by a leaf (`None` for parts that are symmetry copies:
    /// they follow their generator).
    pub boxes: Vec<Option<Obb>>,
    /// New symmetry group of every symmetry node (indexed by node id; `None` elsewhere).
    pub symmetries: Vec<Option<Symmetry>>,
}

/// A substructure decoded from scratch: boxes and a hierarchy over them.
#[derive(Debug, Clone)]
pub struct Substructure {
    /// The decoded boxes, in the input's coordinates.
    pub boxes: Vec<Obb>,
    /// A hierarchy over `boxes` (leaf `part`s index them).
    pub hierarchy: Hierarchy,
}

/// What composition needs from the trained model.
pub trait CompositionModel: NodeScorer {
    /// Encode, decode top-down snapping internal outer codes to the codebook, decode boxes.
    fn adjust(&self, boxes: &[Obb], h: &Hierarchy) -> Result<Adjustment>;
    /// Re-synthesise the substructure rooted at `node` from its inner and outer codes.
    fn synthesize(&self, boxes: &[Obb], h: &Hierarchy, node: NodeId) -> Result<Substructure>;
    /// How far (mean corner distance of a box to its adjusted self, relative to the diagonal)
    /// an adjustment moves shapes that need none: below this an adjustment is noise and
    /// composition does not apply it (`None`: always tried).
    fn adjustment_floor(&self) -> Option<f64> {
        None
    }
    /// Whether the model may change a shape's parts (flexible composition). `None` when it
    /// may; otherwise why not.
    fn refuses_synthesis(&self) -> Option<Error> {
        None
    }
}

/// Every setting of a composition: ranges are checked by [`ComposeOptions::validate`],
/// defaults come from `ComposeOptions::default()`.
#[derive(Debug, Clone)]
pub struct ComposeOptions {
    /// Most optimisation iterations (at most [`MAX_ITERATIONS`]; the structure pass comes on
    /// top).
    pub iterations: usize,
    /// Re-synthesis threshold on eta (1 = exact composition: never re-synthesise).
    pub eta_threshold: f64,
    /// Weight of the error against depth in eta (paper: 0.3).
    pub alpha: f64,
    /// Run hierarchy inference each iteration (off: "No Hierarchy Resampling" ablation).
    pub resample: bool,
    /// Run local adjustment (off: boxes stay where they are, e.g. boxes fitted to a scan;
    /// only structural changes and re-synthesised substructures alter the shape).
    pub adjust: bool,
    /// Settings of hierarchy inference (used when `resample` is on).
    pub resample_options: ResampleOptions,
    /// Stop when an iteration lowers the energy by less than this fraction.
    pub tolerance: f64,
    /// How close (relative to the shape diagonal) a synthesised box must be to an input part to
    /// be taken as that part rather than a new one.
    pub match_distance: f64,
    /// Most substructures re-synthesised in one composition.
    pub max_resyntheses: usize,
    /// Seed of the random draws of hierarchy inference.
    pub seed: u64,
    /// Keep the shape after every iteration in [`Composition::history`] (for benchmarks).
    pub keep_history: bool,
    /// Nodes tried for re-synthesis by the generative decoder per iteration (largest eta
    /// first; 0 = none, the default: on StructMerge the decoded substructures added false
    /// changes and restored nothing the structural edits did not, see docs/results.md).
    pub synthesis_candidates: usize,
    /// Largest substructure (in parts) to re-synthesise (the synthesis decoder's training
    /// range).
    pub synthesis_max_parts: usize,
    /// A re-synthesis is kept only if it lowers the mean internal node error by this fraction.
    pub synthesis_gain: f64,
    /// ... and changes the number of boxes (symmetry instances included) by at most this.
    pub synthesis_max_change: usize,
    /// Refuse adjustments and re-syntheses that leave more boxes out of contact with the
    /// largest connected group (see [`floating_boxes`]).
    pub keep_contact: bool,
    /// Also try structural edits ([`super::edits`]: complete a symmetry with one hole, remove
    /// a duplicate) whose evidence passes `eta_threshold`, before decoded substructures.
    pub structural_edits: bool,
    /// A symmetry completion proposed after adjustment is kept unless it raises the mean
    /// internal node error by more than this fraction.
    pub edit_tolerance: f64,
    /// Propose structural edits on the input as placed, before the first hierarchy inference
    /// and adjustment: twins anywhere, holes in a symmetry within each source
    /// ([`super::edits::propose_within_groups`]). Adjustment pulls a part that lost its mirror
    /// partner onto the plane and moves twins apart, after which neither shows.
    pub edits_on_input: bool,
    /// The input is one consistently placed source (one shape, a scan) rather than sources
    /// joined under the root: holes are looked for in the whole shape.
    pub single_source: bool,
    /// The source of each input part (as [`super::init::Assembly::source_of`]), for finding
    /// holes within each source; `None`: the two groups under the root.
    pub source_of: Option<Vec<usize>>,
    /// Also propose edits on the whole shape after each adjustment (more holes found in noisy
    /// inputs, and more false ones: see docs/results.md).
    pub edits_after_adjustment: bool,
    /// The energy composition lowers: the prior's VQ error plus detachment, overhang and contact
    /// ([`super::energy`]).
    pub energy: super::energy::EnergyWeights,
    /// Attach the sources to each other at their seams ([`super::attach`]) before anything
    /// else and after every kept adjustment (`None`: the sources stay as placed). Set from an
    /// assembly by [`ComposeOptions::for_assembly`] when [`ComposeOptions::attach`] is on.
    pub attachment: Option<super::attach::Attachment>,
    /// Whether [`ComposeOptions::for_assembly`] attaches the sources.
    pub attach: bool,
}

impl Default for ComposeOptions {
    fn default() -> Self {
        ComposeOptions {
            iterations: 20,
            eta_threshold: 0.7,
            alpha: 0.3,
            resample: true,
            adjust: true,
            resample_options: ResampleOptions::default(),
            tolerance: 1e-4,
            match_distance: 0.15,
            max_resyntheses: 1,
            seed: 0,
            keep_history: false,
            synthesis_candidates: 0,
            synthesis_max_parts: 12,
            synthesis_gain: 0.05,
            synthesis_max_change: 1,
            keep_contact: true,
            structural_edits: true,
            edit_tolerance: 0.1,
            edits_on_input: true,
            single_source: false,
            source_of: None,
            edits_after_adjustment: false,
            attachment: None,
            attach: true,
            energy: super::energy::EnergyWeights::default(),
        }
    }
}

/// Most iterations, candidates and rounds a composition accepts (each is far beyond what
/// converges; the bound keeps a mistyped value from running for days).
pub const MAX_ITERATIONS: usize = 10_000;
/// Most candidate regroupings per round of hierarchy inference
/// ([`ResampleOptions::candidates`]).
pub const MAX_CANDIDATES: usize = 1_000;
/// Most rounds of hierarchy inference ([`ResampleOptions::rounds`]).
pub const MAX_ROUNDS: usize = 1_000;

impl ComposeOptions {
    /// Checks every numeric option's range; [`compose`] calls it, so a library caller passing
    /// NaN or an absurd count gets an error naming the option, not a silent fallback.
    pub fn validate(&self) -> Result<()> {
        let finite_at_least = |name: &str, v: f64, lo: f64| {
            if v.is_finite() && v >= lo {
                Ok(())
            } else {
                Err(Error::invalid(
                    format!("composition option {name}"),
                    format!("must be a finite number >= {lo}, got {v}"),
                ))
            }
        };
        let in_unit = |name: &str, v: f64| {
            if (0.0..=1.0).contains(&v) {
                Ok(())
            } else {
                Err(Error::invalid(
                    format!("composition option {name}"),
                    format!("must be between 0 and 1, got {v}"),
                ))
            }
        };
        let at_most = |name: &str, v: usize, hi: usize| {
            if v <= hi {
                Ok(())
            } else {
                Err(Error::invalid(
                    format!("composition option {name}"),
                    format!("must be at most {hi}, got {v}"),
                ))
            }
        };
        finite_at_least("eta (eta_threshold)", self.eta_threshold, 0.0)?;
        in_unit("alpha", self.alpha)?;
        if self.tolerance.is_nan() {
            // -inf is allowed: it turns the early stop off.
            return Err(Error::invalid("composition option tolerance", "is NaN"));
        }
        finite_at_least("match_distance", self.match_distance, 0.0)?;
        finite_at_least("synthesis_gain", self.synthesis_gain, 0.0)?;
        finite_at_least("edit_tolerance", self.edit_tolerance, 0.0)?;
        finite_at_least("resample sigma", self.resample_options.sigma, 0.0)?;
        finite_at_least("resample locality", self.resample_options.locality, 0.0)?;
        let e = &self.energy;
        finite_at_least("energy detachment weight", e.detachment, 0.0)?;
        finite_at_least("energy tolerance", e.tolerance, 0.0)?;
        finite_at_least("energy support weight", e.support, 0.0)?;
        finite_at_least("energy ground tolerance", e.ground_tolerance, 0.0)?;
        at_most("iterations", self.iterations, MAX_ITERATIONS)?;
        at_most("candidates", self.resample_options.candidates, MAX_CANDIDATES)?;
        at_most("rounds", self.resample_options.rounds, MAX_ROUNDS)?;
        if self.resample && self.resample_options.candidates == 0 {
            return Err(Error::invalid(
                "composition option candidates",
                "must be at least 1 when hierarchy inference runs",
            ));
        }
        Ok(())
    }

    /// These options for composing an assembled input: each part's source (for holes within
    /// sources) and, when [`ComposeOptions::attach`] is on, the seams to attach them at.
    pub fn for_assembly(&self, assembly: &super::init::Assembly) -> ComposeOptions {
        ComposeOptions {
            source_of: Some(assembly.source_of.clone()),
            attachment: self.attach.then(|| assembly.attachment.clone()),
            ..self.clone()
        }
    }
}

/// One iteration's record.
#[derive(Debug, Clone, Serialize)]
pub struct IterationLog {
    /// Iteration number from 0 (0 is the structure pass when there is one).
    pub iteration: usize,
    /// Energy after hierarchy inference.
    pub energy_hierarchy: f64,
    /// Energy after adjustment (the iteration's result).
    pub energy: f64,
    /// Hierarchies scored by hierarchy inference (the current one included; 0 when it did
    /// not run).
    pub candidates_scored: usize,
    /// Structural changes kept in this iteration (0 or 1): a re-synthesis or structural edit.
    pub resynthesized_nodes: usize,
    /// Wall time of hierarchy inference, in seconds.
    pub seconds_inference: f64,
    /// Wall time of adjustment and the structural change, in seconds.
    pub seconds_adjustment: f64,
}

/// The result of a composition.
#[derive(Debug, Clone)]
pub struct Composition {
    /// The composed shape; parts it added have no provenance.
    pub shape: Shape,
    /// Parts of the input that synthesis removed.
    pub removed: Vec<Part>,
    /// Indices (in `shape.parts`) of parts that synthesis added.
    pub added: Vec<usize>,
    /// One record per iteration run (the structure pass included).
    pub log: Vec<IterationLog>,
    /// Energy of the input as given, before the sources are attached.
    pub initial_energy: f64,
    /// The shape after each iteration, when [`ComposeOptions::keep_history`] is set.
    pub history: Vec<Shape>,
    /// Every kept re-synthesis or structural edit.
    pub changes: Vec<Change>,
    /// What attaching the sources at the start did (when [`ComposeOptions::attachment`] is set).
    pub attachment: Option<super::attach::AttachReport>,
}

/// eta(S_n) = (E_n / E_max)^alpha * (d_n / d_max)^(1 - alpha) for every internal node (0 at
/// leaves and the root): large for bad, small substructures.
pub fn eta(h: &Hierarchy, errors: &[f64], alpha: f64) -> Vec<f64> {
    let depths = h.depths();
    let order = h.post_order();
    let internal = |id: &NodeId| !matches!(h.nodes[*id], Node::Leaf { .. });
    let e_max = order
        .iter()
        .filter(|id| internal(id))
        .map(|&id| errors[id])
        .fold(0.0f64, f64::max);
    let d_max = order.iter().map(|&id| depths[id]).max().unwrap_or(0);
    let mut out = vec![0.0; h.nodes.len()];
    if e_max <= 0.0 || d_max == 0 {
        return out;
    }
    for id in order.into_iter().filter(internal) {
        out[id] = (errors[id] / e_max).powf(alpha) * (depths[id] as f64 / d_max as f64).powf(1.0 - alpha);
    }
    out
}

/// Whether the shape's centre of mass lies over its support polygon (corners within
/// `ground_tolerance` of the diagonal rest on the ground, as the scorecard counts them).
pub fn stands(shape: &Shape, ground_tolerance: f64) -> bool {
    let boxes: Vec<Obb> = shape.placed_boxes().iter().map(|b| b.obb).collect();
    crate::geom::support::support_with(&boxes, ground_tolerance).stands
}

/// Contact tolerance of [`floating_boxes`], relative to the shape diagonal.
pub const CONTACT_TOLERANCE: f64 = 0.02;

/// Boxes (symmetry instances included) outside the largest group of boxes connected by
/// contact within [`CONTACT_TOLERANCE`] of the diagonal.
pub fn floating_boxes(shape: &Shape) -> usize {
    let boxes: Vec<Obb> = shape.placed_boxes().iter().map(|b| b.obb).collect();
    // Composition asks again for shapes it has already counted (the current shape after
    // every trial): the last few answers are remembered, keyed by the exact boxes.
    thread_local! {
        static RECENT: std::cell::RefCell<Vec<(Vec<u64>, usize)>> = const { std::cell::RefCell::new(Vec::new()) };
    }
    let key: Vec<u64> = boxes
        .iter()
        .flat_map(|b| {
            let v = [b.center, b.lengths, b.axes[0], b.axes[1], b.axes[2]];
            (0..15).map(move |k| v[k / 3][k % 3].to_bits())
        })
        .collect();
    if let Some(n) = RECENT.with(|r| r.borrow().iter().find(|(k, _)| *k == key).map(|e| e.1)) {
        return n;
    }
    let tol = CONTACT_TOLERANCE * crate::geom::contact::shape_diagonal(&boxes);
    let largest = crate::geom::contact::contact_components(&boxes, tol)
        .iter()
        .map(|c| c.len())
        .max()
        .unwrap_or(0);
    let n = boxes.len() - largest;
    RECENT.with(|r| {
        let mut r = r.borrow_mut();
        if r.len() >= 4 {
            r.remove(0);
        }
        r.push((key, n));
    });
    n
}

/// Mean corner distance between the parts of two versions of a shape (same parts), relative
/// to the first one's diagonal.
pub fn mean_shift(before: &Shape, after: &Shape) -> f64 {
    let n = before.parts.len().min(after.parts.len());
    if n == 0 {
        return 0.0;
    }
    let sum: f64 = (0..n)
        .map(|i| before.parts[i].obb.corner_distance(&after.parts[i].obb))
        .sum();
    sum / n as f64 / before.diagonal().max(1e-12)
}

/// Mean node error over the internal nodes of `h` (0 when there are none).
pub fn mean_internal_error(h: &Hierarchy, errors: &[f64]) -> f64 {
    let internal: Vec<f64> = h
        .post_order()
        .into_iter()
        .filter(|&id| !matches!(h.nodes[id], Node::Leaf { .. }))
        .map(|id| errors[id])
        .collect();
    if internal.is_empty() {
        0.0
    } else {
        internal.iter().sum::<f64>() / internal.len() as f64
    }
}

/// Nodes worth trying to re-synthesise (not under a group with explicit copies): internal, not the root, eta above the threshold, with
/// a size the synthesis decoder was trained on; largest eta first, at most
/// `synthesis_candidates` of them.
fn synthesis_candidates(h: &Hierarchy, etas: &[f64], opts: &ComposeOptions) -> Vec<NodeId> {
    let parents = h.parents();
    let mut c: Vec<NodeId> = h
        .post_order()
        .into_iter()
        .filter(|&id| {
            id != h.root && !matches!(h.nodes[id], Node::Leaf { .. }) && etas[id] > opts.eta_threshold
        })
        .filter(|&id| (2..=opts.synthesis_max_parts).contains(&h.all_parts(id).len()))
        .filter(|&id| !h.under_explicit_copies(&parents, id))
        .collect();
    c.sort_by(|&a, &b| etas[b].total_cmp(&etas[a]));
    c.truncate(opts.synthesis_candidates);
    c
}

/// Applies an adjustment to the shape: leaves take their new box, symmetry nodes their new
/// group, and explicit copies are regenerated from their generator parts so groups stay
/// consistent (inner groups first, so a nested group copies already regenerated boxes).
pub fn apply_adjustment(shape: &mut Shape, adj: &Adjustment) -> Result<()> {
    let h = shape
        .hierarchy
        .as_mut()
        .ok_or_else(|| Error::invalid("composition", "shape has no hierarchy"))?;
    for (i, b) in adj.boxes.iter().enumerate() {
        if let Some(b) = b {
            shape.parts[i].obb = *b;
        }
    }
    for (id, node) in h.nodes.iter_mut().enumerate() {
        if let Node::Sym { symmetry, copies, .. } = node {
            if let Some(Some(s)) = adj.symmetries.get(id) {
                // A group with real copies must keep its instance count.
                if copies.is_empty() || s.count() == symmetry.count() {
                    *symmetry = *s;
                }
            }
        }
    }
    shape.sync_explicit_copies();
    Ok(())
}

/// Replaces the subtree at `node` by a synthesised substructure. Its boxes (with every implied
/// symmetry instance made an explicit copy) are matched greedily, by box error, to the parts
/// the subtree had: matched parts keep their identity (mesh, provenance) and take the new box,
/// new boxes become added parts, unmatched old parts are removed. A box and a part only match
/// when their corners are within `match_distance` of each other ([`Obb::corner_distance`]).
/// Returns (removed parts, indices of added parts) in the new shape.
pub fn splice_substructure(
    shape: &mut Shape,
    node: NodeId,
    sub: &Substructure,
    match_distance: f64,
) -> Result<(Vec<Part>, Vec<usize>)> {
    let h = shape
        .hierarchy
        .clone()
        .ok_or_else(|| Error::invalid("composition", "shape has no hierarchy"))?;
    sub.hierarchy.validate(sub.boxes.len())?;
    let old_parts = h.all_parts(node);
    // New subtree with every symmetry instance as its own box.
    let mut boxes = sub.boxes.clone();
    let (sh, _) = make_instances_explicit(&sub.hierarchy, &mut boxes);
    // Greedy matching of new boxes to old parts.
    let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
    for (bi, b) in boxes.iter().enumerate() {
        for &p in &old_parts {
            if b.corner_distance(&shape.parts[p].obb) <= match_distance {
                pairs.push((box_error(b, &shape.parts[p].obb), bi, p));
            }
        }
    }
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut box_part: Vec<Option<usize>> = vec![None; boxes.len()];
    let mut used = std::collections::HashSet::new();
    for (_, bi, p) in pairs {
        if box_part[bi].is_none() && !used.contains(&p) {
            box_part[bi] = Some(p);
            used.insert(p);
        }
    }
    // New part list: untouched parts, then matched/added ones.
    let keep: Vec<usize> = (0..shape.parts.len())
        .filter(|p| !old_parts.contains(p) || used.contains(p))
        .collect();
    let removed: Vec<Part> = old_parts
        .iter()
        .filter(|p| !used.contains(p))
        .map(|&p| shape.parts[p].clone())
        .collect();
    let mut new_index = vec![usize::MAX; shape.parts.len()];
    let mut parts: Vec<Part> = Vec::with_capacity(keep.len());
    for &p in &keep {
        new_index[p] = parts.len();
        parts.push(shape.parts[p].clone());
    }
    let mut added = Vec::new();
    let mut sub_part = vec![0usize; boxes.len()];
    for (bi, b) in boxes.iter().enumerate() {
        sub_part[bi] = match box_part[bi] {
            Some(p) => {
                parts[new_index[p]].obb = *b;
                new_index[p]
            }
            None => {
                // No provenance: a synthesised part.
                let part = Part::from_obb(*b);
                parts.push(part);
                added.push(parts.len() - 1);
                parts.len() - 1
            }
        };
    }
    // Rebuild the hierarchy: copy everything, replacing `node` by the new subtree.
    let mut out = Hierarchy {
        root: 0,
        nodes: vec![],
    };
    fn copy(
        h: &Hierarchy,
        id: NodeId,
        target: NodeId,
        sub: &Hierarchy,
        sub_part: &[usize],
        map: &[usize],
        out: &mut Hierarchy,
    ) -> NodeId {
        if id == target {
            return sub.graft_into(sub.root, out, &|p| sub_part[p]);
        }
        let n = match &h.nodes[id] {
            Node::Leaf { part } => Node::Leaf { part: map[*part] },
            Node::Adj { left, right } => {
                let l = copy(h, *left, target, sub, sub_part, map, out);
                let r = copy(h, *right, target, sub, sub_part, map, out);
                Node::Adj { left: l, right: r }
            }
            Node::Sym {
                child,
                symmetry,
                copies,
            } => {
                let c = copy(h, *child, target, sub, sub_part, map, out);
                Node::Sym {
                    child: c,
                    symmetry: *symmetry,
                    copies: copies.iter().map(|&p| map[p]).collect(),
                }
            }
        };
        out.push(n)
    }
    out.root = copy(&h, h.root, node, &sh, &sub_part, &new_index, &mut out);
    shape.parts = parts;
    shape.hierarchy = Some(out.compacted());
    shape.validate()?;
    Ok((removed, added))
}

/// A re-synthesis or structural edit under consideration.
struct Candidate {
    shape: Shape,
    /// Input parts it removes.
    removed: Vec<Part>,
    /// What it does, for [`Composition::changes`].
    change: Change,
    /// It is kept only if its mean internal node error stays below this.
    bar: f64,
    /// A structural edit (tried in order, first acceptable one kept) rather than a decoded
    /// substructure (best one kept).
    edit: bool,
    /// For a completion: the box it mirrors or turns, and the new part's index.
    completes: Option<(Obb, usize)>,
}

/// Whether a completion leaves its new part touching nothing while the box it copies touches
/// something: on the input as placed, where contact across the roughly placed sources means
/// nothing, the new part should stand as its source part stands.
fn new_part_floats(shape: &Shape, source: &Obb, new: usize) -> bool {
    let placed = shape.placed_boxes();
    let boxes: Vec<Obb> = placed.iter().map(|b| b.obb).collect();
    let graph = crate::geom::contact::ContactGraph::build(&boxes, CONTACT_TOLERANCE);
    let (Some(n), Some(src)) = (
        placed.iter().position(|b| b.part == new && b.instance == 0),
        boxes.iter().position(|b| b == source),
    ) else {
        return true;
    };
    graph.neighbors(n).is_empty() && graph.neighbors(src).iter().any(|&j| j != n)
}

/// Node errors and the energy ([`super::energy`]) of a shape under its own hierarchy.
pub(crate) fn total_energy(
    model: &dyn CompositionModel,
    shape: &Shape,
    weights: &super::energy::EnergyWeights,
) -> Result<(Vec<f64>, f64)> {
    let h = shape
        .hierarchy
        .as_ref()
        .expect("composition shapes have hierarchies");
    let e = model
        .node_errors(&shape.boxes(), std::slice::from_ref(h))?
        .remove(0);
    let total = super::energy::combine(energy(&e), shape, weights);
    Ok((e, total))
}

/// Why a structural edit removed a part.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RemovalReason {
    /// It duplicates another part (a twin in the same place).
    Duplicate,
    /// It is a slab stacked on a part of another source doing the same job (two seats).
    StackedAcrossSources,
}

impl std::fmt::Display for RemovalReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            RemovalReason::Duplicate => "a duplicate",
            RemovalReason::StackedAcrossSources => "stacked on a part of another source doing its job",
        })
    }
}

/// A structural change a composition kept, with the evidence for it ([`Composition::changes`]).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Change {
    /// An input part taken out by a structural edit.
    Removed {
        /// Iteration that kept the change (0 is the structure pass when there is one).
        iteration: usize,
        /// Index of the part in the shape before the change.
        part: usize,
        /// Why it was proposed.
        reason: RemovalReason,
        /// The geometric evidence for the edit (it passed `eta_threshold`).
        evidence: f64,
        /// The energy of the shape with the edit applied.
        energy: f64,
    },
    /// A part added to complete a symmetry with one hole.
    Added {
        /// Iteration that kept the change.
        iteration: usize,
        /// Index of the new part in the shape after the change.
        part: usize,
        /// The symmetry completed ([`Symmetry::kind_name`]).
        symmetry: String,
        /// The geometric evidence for the edit.
        evidence: f64,
        /// The energy of the shape with the edit applied.
        energy: f64,
    },
    /// The groups resting on the ground on one side mirrored to the other, so that a shape
    /// that tipped over stands ([`super::edits::propose_support`]).
    Supported {
        /// Iteration that kept the change.
        iteration: usize,
        /// Groups mirrored.
        groups: usize,
        /// Boxes the mirrored groups added (implied symmetry instances).
        added_boxes: usize,
        /// The energy of the shape with the edit applied.
        energy: f64,
    },
    /// A substructure decoded anew by the synthesis decoder.
    Resynthesized {
        /// Iteration that kept the change.
        iteration: usize,
        /// The hierarchy node whose substructure was replaced.
        node: NodeId,
        /// That node's eta (why it was picked).
        eta: f64,
    },
}

impl std::fmt::Display for Change {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Change::Removed {
                iteration,
                part,
                reason,
                evidence,
                energy,
            } => write!(
                f,
                "iteration {iteration}: removed part {part} ({reason}), evidence {evidence:.2}, energy {energy:.3}"
            ),
            Change::Supported {
                iteration,
                groups,
                added_boxes,
                energy,
            } => write!(
                f,
                "iteration {iteration}: mirrored {groups} group(s) resting on the ground ({added_boxes} boxes) so the shape stands, energy {energy:.3}"
            ),
            Change::Added {
                iteration,
                symmetry,
                evidence,
                energy,
                ..
            } => write!(
                f,
                "iteration {iteration}: added a part completing a {symmetry} symmetry, evidence {evidence:.2}, energy {energy:.3}"
            ),
            Change::Resynthesized { iteration, node, eta } => {
                write!(f, "iteration {iteration}: re-synthesised node {node} (eta {eta:.2})")
            }
        }
    }
}

/// Runs the optimisation on an assembled input shape (parts + initial hierarchy).
///
/// Below eta_T = 1, a structure pass comes first (logged as iteration 0): structural edits on
/// the input as placed ([`ComposeOptions::edits_on_input`]). Then each iteration: hierarchy
/// inference (never raises the energy), then local adjustment, kept only if it lowers the
/// energy, then at most one structural change (at most `max_resyntheses` in all, the structure
/// pass's included): a structural edit whose evidence exceeds the threshold (with
/// [`ComposeOptions::edits_after_adjustment`]), or else a re-synthesis of a substructure whose
/// eta does (with [`ComposeOptions::synthesis_candidates`]). Stops when the energy falls by
/// less than `tolerance` (relative) in an iteration without re-synthesis, or after
/// `iterations`.
pub fn compose(model: &dyn CompositionModel, input: &Shape, opts: &ComposeOptions) -> Result<Composition> {
    compose_observed(model, input, opts, &mut |_, _| {})
}

/// [`compose`], calling `observe` after every iteration with its log and the shape as it
/// stands (for live progress: a server streaming the boxes, a progress bar).
pub fn compose_observed(
    model: &dyn CompositionModel,
    input: &Shape,
    opts: &ComposeOptions,
    observe: &mut dyn FnMut(&IterationLog, &Shape),
) -> Result<Composition> {
    check_input(model, input, opts)?;
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
    let mut shape = with_provenance(input);
    let (_, initial_energy) = total_energy(model, &shape, &opts.energy)?;
    let mut current = initial_energy;
    let mut attachment = None;
    if let Some(a) = &opts.attachment {
        let (attached, report) = attach_at_start(&shape, a, &opts.energy);
        shape = attached;
        current = total_energy(model, &shape, &opts.energy)?.1;
        attachment = Some(report);
    }
    let mut credit = super::energy::contact_credit(&shape, &opts.energy);
    let (mut removed, mut changes, mut log, mut history) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut resyntheses = 0;
    // At most one support completion, outside the budget of structural changes.
    let mut supported = false;
    let structure_pass =
        opts.structural_edits && opts.edits_on_input && opts.eta_threshold < 1.0 && opts.max_resyntheses > 0;
    for iteration in 0..opts.iterations + usize::from(structure_pass) {
        // The structure pass: only structural changes, on the input's geometry.
        let settle = !(structure_pass && iteration == 0);
        let t0 = std::time::Instant::now();
        let (mut candidates_scored, mut energy_hierarchy) = (0, current);
        if opts.resample && settle {
            let h = shape.hierarchy.as_ref().expect("has hierarchy");
            let out = infer_hierarchy(model, &shape.boxes(), h, &opts.resample_options, &mut rng)?;
            candidates_scored = out.candidates_scored;
            energy_hierarchy = super::energy::combine(out.energy_after, &shape, &opts.energy);
            shape.hierarchy = Some(out.hierarchy);
        }
        let t1 = std::time::Instant::now();
        let (errors, mut after) = adjust_step(model, &mut shape, energy_hierarchy, opts, settle)?;
        let mut resynthesized = 0;
        if resyntheses < opts.max_resyntheses && opts.eta_threshold < 1.0 {
            if let Some(kept) = structural_change(model, &shape, &errors, opts, settle, iteration)? {
                tracing::debug!(shape = %input.id, "{}", kept.change);
                changes.push(kept.change);
                shape = kept.shape;
                removed.extend(kept.removed);
                resyntheses += 1;
                resynthesized = 1;
                after = total_energy(model, &shape, &opts.energy)?.1;
            }
        }
        if !supported && opts.structural_edits && opts.eta_threshold < 1.0 {
            if let Some(kept) = support_step(model, &shape, opts, iteration)? {
                tracing::debug!(shape = %input.id, "{}", kept.change);
                if let Change::Supported { energy, .. } = kept.change {
                    after = energy;
                }
                changes.push(kept.change);
                shape = kept.shape;
                supported = true;
                resynthesized += 1;
            }
        }
        log.push(IterationLog {
            iteration,
            energy_hierarchy,
            energy: after,
            candidates_scored,
            resynthesized_nodes: resynthesized,
            seconds_inference: (t1 - t0).as_secs_f64(),
            seconds_adjustment: t1.elapsed().as_secs_f64(),
        });
        if let Some(last) = log.last() {
            observe(last, &shape);
        }
        if opts.keep_history {
            history.push(shape.clone());
        }
        // Relative to the energy without the contact term's credit, which can take the total
        // near zero (the stopping rule would then never, or always, fire).
        let relative = (current - after) / (current + credit).abs().max(1e-12);
        current = after;
        credit = super::energy::contact_credit(&shape, &opts.energy);
        if settle && resynthesized == 0 && relative < opts.tolerance {
            break;
        }
    }
    if let Some(a) = opts.attachment.as_ref().filter(|a| a.options.flush_seams) {
        // The last iteration's frame shows the result as returned.
        if super::attach::flush_seams(&mut shape, a.options.ground_tolerance) > 0 {
            if let Some(last) = history.last_mut() {
                *last = shape.clone();
            }
        }
    }
    let added = (0..shape.parts.len())
        .filter(|&i| shape.parts[i].provenance.is_none())
        .collect();
    Ok(Composition {
        shape,
        removed,
        added,
        log,
        initial_energy,
        history,
        changes,
        attachment,
    })
}

/// The checks [`compose`] makes before anything runs.
fn check_input(model: &dyn CompositionModel, input: &Shape, opts: &ComposeOptions) -> Result<()> {
    opts.validate()?;
    input.validate()?;
    if input.parts.len() < 2 {
        return Err(Error::invalid("composition", "needs at least two parts"));
    }
    if input.hierarchy.is_none() {
        return Err(Error::invalid("composition", "the input needs a hierarchy"));
    }
    if let Some(of) = &opts.source_of {
        if of.len() != input.parts.len() {
            return Err(Error::invalid(
                "composition",
                format!(
                    "{} source indices given for {} parts",
                    of.len(),
                    input.parts.len()
                ),
            ));
        }
    }
    if opts.eta_threshold < 1.0 && opts.max_resyntheses > 0 {
        if let Some(e) = model.refuses_synthesis() {
            return Err(e);
        }
    }
    Ok(())
}

/// The input with a provenance on every part, so synthesised parts (without one) stand out.
fn with_provenance(input: &Shape) -> Shape {
    let mut shape = input.clone();
    for (i, part) in shape.parts.iter_mut().enumerate() {
        part.provenance.get_or_insert_with(|| Provenance {
            shape: input.id.clone(),
            part: i,
        });
    }
    shape
}

/// Attaching the sources, or only settling them (floating groups moved to touch, legs
/// grounded), or neither: whichever stands and holds together best (the physical terms of the
/// energy; attached first among equals). The prior is not asked here: on cross-shape merges it
/// often preferred the unattached placement, legs hanging and all (see docs/results.md).
fn attach_at_start(
    shape: &Shape,
    a: &super::attach::Attachment,
    weights: &super::energy::EnergyWeights,
) -> (Shape, super::attach::AttachReport) {
    let mut attached = shape.clone();
    let mut report = super::attach::attach(&mut attached, a);
    super::attach::settle(&mut attached, &a.options);
    let mut settled = shape.clone();
    super::attach::settle(&mut settled, &a.options);
    // Placements compete on how far apart the pieces are and how the shape stands; not on how
    // many pairs touch, which sinking a source into the other raises too.
    let weights = super::energy::EnergyWeights {
        contact: 0.0,
        ..*weights
    };
    let mut best: Option<(f64, Shape, bool)> = None;
    for (candidate, is_attached) in [(attached, true), (settled, false), (shape.clone(), false)] {
        let e = super::energy::physical(&candidate, &weights);
        if best.as_ref().is_none_or(|b| e < b.0 - 1e-9) {
            best = Some((e, candidate, is_attached));
        }
    }
    let (_, chosen, is_attached) = best.expect("three candidates");
    report.applied = is_attached;
    (chosen, report)
}

/// One local adjustment pass (when `settle` and [`ComposeOptions::adjust`]), kept when it is
/// decisive, lowers the energy below `energy_hierarchy` and leaves no more boxes floating.
/// Returns the node errors and energy of the shape kept.
fn adjust_step(
    model: &dyn CompositionModel,
    shape: &mut Shape,
    energy_hierarchy: f64,
    opts: &ComposeOptions,
    settle: bool,
) -> Result<(Vec<f64>, f64)> {
    let mut adjusted = shape.clone();
    // An adjustment within the model's noise floor is reconstruction error, not a repair.
    let mut decisive = true;
    if opts.adjust && settle {
        let adj = model.adjust(
            &adjusted.boxes(),
            adjusted.hierarchy.as_ref().expect("has hierarchy"),
        )?;
        apply_adjustment(&mut adjusted, &adj)?;
        decisive = model
            .adjustment_floor()
            .is_none_or(|f| mean_shift(shape, &adjusted) > f);
        if let Some(a) = &opts.attachment {
            super::attach::attach(&mut adjusted, a);
            super::attach::settle(&mut adjusted, &a.options);
        }
    }
    let (errors, after) = total_energy(model, &adjusted, &opts.energy)?;
    // The prior knows nothing about contact: an adjustment that lowers the energy but leaves
    // more boxes floating is refused (a guard the paper does not have).
    // Checked only when the energy dropped (the contact graph is the costlier test).
    // Nor, once the sources are attached, one that tips over a shape that stood.
    let g = opts.energy.ground_tolerance;
    let keeps_contact = || {
        !opts.keep_contact
            || (floating_boxes(&adjusted) <= floating_boxes(shape)
                && (opts.attachment.is_none() || stands(&adjusted, g) || !stands(shape, g)))
    };
    // The contact term may refuse an adjustment that breaks contacts, not carry one that only
    // touches more pairs: sinking boxes into each other does that too (a chair's back slats
    // drawn into a bundle, measured on bench cross), so it must lower the energy without it
    // as well.
    let credit = |s: &Shape| super::energy::contact_credit(s, &opts.energy);
    let lower_without_credit = || after + credit(&adjusted) < energy_hierarchy + credit(shape);
    if decisive && after < energy_hierarchy && lower_without_credit() && keeps_contact() {
        *shape = adjusted;
        Ok((errors, after))
    } else {
        Ok((total_energy(model, shape, &opts.energy)?.0, energy_hierarchy))
    }
}

/// The support completion of a shape that tips over ([`super::edits::propose_support`]),
/// kept when no more boxes float and the physical terms of the energy (detachment and
/// overhang; not contact) drop.
fn support_step(
    model: &dyn CompositionModel,
    shape: &Shape,
    opts: &ComposeOptions,
    iteration: usize,
) -> Result<Option<Kept>> {
    if opts.energy.support <= 0.0 {
        return Ok(None);
    }
    let Some(edit) = super::edits::propose_support(shape, opts.energy.ground_tolerance) else {
        return Ok(None);
    };
    // Not re-attached: the mirrored legs meet the seat where their originals do.
    let Ok(trial) = super::edits::apply(shape, &edit) else {
        return Ok(None);
    };
    if opts.keep_contact && floating_boxes(&trial) > floating_boxes(shape) {
        return Ok(None);
    }
    // Not the contact term: new legs always touch more pairs.
    let weights = super::energy::EnergyWeights {
        contact: 0.0,
        ..opts.energy
    };
    let (before, after) = (
        super::energy::physical(shape, &weights),
        super::energy::physical(&trial, &weights),
    );
    // The prior is not asked: it scores a chair's own rear legs put back this way as it scores
    // the chair (mean internal error 0.744 against 0.719 on 200 test chairs,
    // `examples/support_probe`), but raises new legs under a seat of another source by two to
    // three times, plausible and implausible alike (see docs/results.md).
    if after >= before {
        return Ok(None);
    }
    let energy = total_energy(model, &trial, &opts.energy)?.1;
    let groups = match &edit.kind {
        super::edits::EditKind::Support { nodes, .. } => nodes.len(),
        _ => 0,
    };
    let change = Change::Supported {
        iteration,
        groups,
        added_boxes: trial
            .placed_boxes()
            .len()
            .saturating_sub(shape.placed_boxes().len()),
        energy,
    };
    Ok(Some(Kept {
        shape: trial,
        removed: vec![],
        change,
    }))
}

/// A structural change that was kept: the new shape, the input parts it took out, and what
/// it was.
struct Kept {
    shape: Shape,
    removed: Vec<Part>,
    change: Change,
}

/// What a candidate change is measured against.
struct Baseline {
    /// Mean internal node error of the current shape.
    mean: f64,
    /// [`ComposeOptions::match_distance`] in the shape's units.
    reach: f64,
    /// Boxes (symmetry instances included) of the current shape.
    boxes: usize,
    /// Its floating boxes (0 without [`ComposeOptions::keep_contact`]).
    floating: usize,
    /// Whether it stands ([`stands`]; false without [`ComposeOptions::keep_contact`] or
    /// [`ComposeOptions::attachment`]): a change must not tip it over. (Not asked of merges
    /// without attachment: on StructMerge's noisy real parts whether a shape stands flips with
    /// the noise, and the guard cost exact merges 0.564 -> 0.585.)
    stands: bool,
}

/// The structural change of one iteration: structural edits first, best supported first (the
/// first one the checks accept is kept); only when none is, decoded substructures compete on
/// their mean error.
fn structural_change(
    model: &dyn CompositionModel,
    shape: &Shape,
    errors: &[f64],
    opts: &ComposeOptions,
    settle: bool,
    iteration: usize,
) -> Result<Option<Kept>> {
    let h = shape.hierarchy.clone().expect("has hierarchy");
    let base = Baseline {
        mean: mean_internal_error(&h, errors),
        reach: opts.match_distance * shape.diagonal(),
        boxes: shape.placed_boxes().len(),
        floating: if opts.keep_contact {
            floating_boxes(shape)
        } else {
            0
        },
        stands: opts.keep_contact && opts.attachment.is_some() && stands(shape, opts.energy.ground_tolerance),
    };
    let mut candidates = if opts.structural_edits {
        edit_candidates(model, shape, opts, settle, iteration, &base)?
    } else {
        Vec::new()
    };
    if settle {
        let etas = eta(&h, errors, opts.alpha);
        for node in synthesis_candidates(&h, &etas, opts) {
            let sub = model.synthesize(&shape.boxes(), &h, node)?;
            let mut trial = shape.clone();
            if let Ok((removed, _)) = splice_substructure(&mut trial, node, &sub, base.reach) {
                candidates.push(Candidate {
                    shape: trial,
                    removed,
                    change: Change::Resynthesized {
                        iteration,
                        node,
                        eta: etas[node],
                    },
                    // A decoded substructure must earn its place.
                    bar: base.mean * (1.0 - opts.synthesis_gain),
                    edit: false,
                    completes: None,
                });
            }
        }
    }
    pick_candidate(model, candidates, opts, settle, &base)
}

/// The structural edits proposed for `shape` whose evidence passes the threshold, applied (and
/// re-attached), ranked by evidence and then energy.
fn edit_candidates(
    model: &dyn CompositionModel,
    shape: &Shape,
    opts: &ComposeOptions,
    settle: bool,
    iteration: usize,
    base: &Baseline,
) -> Result<Vec<Candidate>> {
    use super::edits::{self, EditKind};
    use RemovalReason::{Duplicate, StackedAcrossSources};
    let proposed: Vec<(edits::Edit, RemovalReason)> = if settle {
        if opts.edits_after_adjustment {
            edits::propose(shape, base.reach)
                .into_iter()
                .map(|e| (e, Duplicate))
                .collect()
        } else {
            Vec::new()
        }
    } else {
        // On the input as placed: twins anywhere, slabs of two sources doing one job, holes
        // within a source (across roughly placed sources every symmetry shows holes).
        let mut proposed: Vec<_> = edits::propose_removals(shape)
            .into_iter()
            .map(|e| (e, Duplicate))
            .collect();
        if !opts.single_source {
            let expected = |p: usize, q: usize| {
                opts.attachment
                    .as_ref()
                    .is_some_and(|a| super::attach::replaces_neighbour(shape, a, p, q, 0.9))
            };
            proposed.extend(
                edits::propose_stacked(shape, opts.source_of.as_deref(), &expected)
                    .into_iter()
                    .map(|e| (e, StackedAcrossSources)),
            );
        }
        let completions = if opts.single_source {
            edits::propose_completions(shape, base.reach)
        } else {
            edits::propose_within_groups(shape, base.reach, opts.source_of.as_deref())
        };
        // (A completion's reason is never read.)
        proposed.extend(completions.into_iter().map(|e| (e, Duplicate)));
        proposed
    };
    let mut ranked: Vec<(f64, f64, Candidate)> = Vec::new();
    for (edit, reason) in proposed
        .into_iter()
        .filter(|(e, _)| e.evidence > opts.eta_threshold)
    {
        let Ok(mut trial) = edits::apply(shape, &edit) else {
            continue;
        };
        // A removed part's neighbours attach to what is left.
        if let Some(a) = &opts.attachment {
            super::attach::attach(&mut trial, a);
            super::attach::settle(&mut trial, &a.options);
        }
        // Between edits the geometry supports equally (either of two stacked slabs), the
        // lower energy goes first.
        let energy = total_energy(model, &trial, &opts.energy)?.1;
        let evidence = edit.evidence;
        let (removed, change, bar, completes) = match edit.kind {
            EditKind::Support { .. } => continue,
            // A twin is the geometry's own verdict; the prior is not asked.
            EditKind::Remove { part } => (
                vec![shape.parts[part].clone()],
                Change::Removed {
                    iteration,
                    part,
                    reason,
                    evidence,
                    energy,
                },
                f64::INFINITY,
                None,
            ),
            EditKind::Complete { symmetry, source } => (
                vec![],
                Change::Added {
                    iteration,
                    part: trial.parts.len() - 1,
                    symmetry: symmetry.kind_name().to_string(),
                    evidence,
                    energy,
                },
                // (At least a hair above, so a perfect shape can still grow.) A hole within a
                // source on the unadjusted input is the geometry's own verdict, as a twin is.
                if settle {
                    base.mean * (1.0 + opts.edit_tolerance) + 1e-12
                } else {
                    f64::INFINITY
                },
                shape
                    .placed_boxes()
                    .get(source)
                    .map(|b| (b.obb, trial.parts.len() - 1)),
            ),
        };
        ranked.push((
            evidence,
            energy,
            Candidate {
                shape: trial,
                removed,
                change,
                bar,
                edit: true,
                completes,
            },
        ));
    }
    ranked.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.total_cmp(&b.1)));
    Ok(ranked.into_iter().map(|(_, _, c)| c).collect())
}

/// The candidate kept: the first structural edit that passes every check, else the decoded
/// substructure with the lowest mean internal node error below its bar. A decoded
/// substructure is judged by the mean, not the sum, so adding a part is not penalised for its
/// nodes.
fn pick_candidate(
    model: &dyn CompositionModel,
    candidates: Vec<Candidate>,
    opts: &ComposeOptions,
    settle: bool,
    base: &Baseline,
) -> Result<Option<Kept>> {
    let mut best: Option<(f64, Kept)> = None;
    for c in candidates {
        if c.edit && best.is_some() {
            break;
        }
        // The new substructure gets one adjustment pass, as the rest already had.
        let th = c.shape.hierarchy.clone().expect("has hierarchy");
        let mut adjusted = c.shape.clone();
        if opts.adjust && settle {
            let adj = model.adjust(&c.shape.boxes(), &th)?;
            apply_adjustment(&mut adjusted, &adj)?;
        }
        let (e_trial, _) = total_energy(model, &c.shape, &opts.energy)?;
        let (e_adj, _) = total_energy(model, &adjusted, &opts.energy)?;
        let (m_trial, m_adj) = (
            mean_internal_error(&th, &e_trial),
            mean_internal_error(&th, &e_adj),
        );
        let (m, candidate) = if m_adj < m_trial {
            (m_adj, adjusted)
        } else {
            (m_trial, c.shape)
        };
        // One re-synthesis fixes a part too many or too few; a substructure decoded with a very
        // different count is the decoder falling back to a generic layout (and collapsing a
        // substructure would also game the mean error).
        if candidate.placed_boxes().len().abs_diff(base.boxes) > opts.synthesis_max_change {
            continue;
        }
        // On the input as placed the sources stand apart and contact across them says nothing
        // (a completed leg floats when the seat above it came from the other source): a new
        // part need only stand as the part it copies does.
        let floats = match (settle, c.completes) {
            (false, Some((source, new))) => new_part_floats(&candidate, &source, new),
            _ => floating_boxes(&candidate) > base.floating,
        };
        if opts.keep_contact && floats {
            continue;
        }
        if base.stands && !stands(&candidate, opts.energy.ground_tolerance) {
            continue;
        }
        if m < c.bar && (c.edit || best.as_ref().is_none_or(|b| m < b.0)) {
            let kept = Kept {
                shape: candidate,
                removed: c.removed,
                change: c.change,
            };
            best = Some((m, kept));
        }
    }
    Ok(best.map(|(_, k)| k))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::metrics::merge_error;
    use crate::geom::Vec3;

    /// A stand-in for the network: plausible = close to a known layout. Node error = summed
    /// box error of its leaves against the layout; adjustment moves boxes halfway there;
    /// synthesis returns the layout's boxes nearest to the node's boxes, plus the missing ones.
    struct Oracle {
        truth: Vec<Obb>,
    }

    impl Oracle {
        fn nearest(&self, b: &Obb) -> Obb {
            *self
                .truth
                .iter()
                .min_by(|x, y| box_error(b, x).total_cmp(&box_error(b, y)))
                .unwrap()
        }
    }

    impl NodeScorer for Oracle {
        fn node_errors(&self, boxes: &[Obb], hs: &[Hierarchy]) -> Result<Vec<Vec<f64>>> {
            Ok(hs
                .iter()
                .map(|h| {
                    (0..h.nodes.len())
                        .map(|id| match h.nodes[id] {
                            Node::Leaf { .. } => 0.0,
                            _ => h
                                .leaf_parts(id)
                                .iter()
                                .map(|&p| box_error(&boxes[p], &self.nearest(&boxes[p])))
                                .sum(),
                        })
                        .collect()
                })
                .collect())
        }
    }

    impl CompositionModel for Oracle {
        fn adjust(&self, boxes: &[Obb], _h: &Hierarchy) -> Result<Adjustment> {
            Ok(Adjustment {
                boxes: boxes
                    .iter()
                    .map(|b| {
                        let t = self.nearest(b);
                        Some(Obb::from_frame(
                            (b.center + t.center) * 0.5,
                            (b.lengths + t.lengths) * 0.5,
                            t.axes[0],
                            t.axes[1],
                        ))
                    })
                    .collect(),
                symmetries: vec![],
            })
        }

        fn synthesize(&self, _boxes: &[Obb], _h: &Hierarchy, _node: NodeId) -> Result<Substructure> {
            // The last two layout boxes, side by side.
            let boxes = self.truth[2..].to_vec();
            let mut h = Hierarchy::leaf(0);
            let l = h.push(Node::Leaf { part: 1 });
            h.root = h.push(Node::Adj { left: 0, right: l });
            Ok(Substructure { boxes, hierarchy: h })
        }
    }

    fn unit(x: f64, y: f64) -> Obb {
        Obb::axis_aligned(Vec3::new(x, y, 0.0), Vec3::new(0.5, 0.5, 0.5))
    }

    /// A seat on legs at the given (x, z) corners; every part a leaf of a chain.
    fn stool(legs: &[(f64, f64)]) -> Shape {
        let mut parts = vec![Part::from_obb(Obb::axis_aligned(
            Vec3::new(0.0, 0.55, 0.0),
            Vec3::new(0.6, 0.1, 0.6),
        ))];
        parts.extend(legs.iter().map(|&(x, z)| {
            Part::from_obb(Obb::axis_aligned(
                Vec3::new(x, 0.25, z),
                Vec3::new(0.06, 0.5, 0.06),
            ))
        }));
        let n = parts.len();
        Shape::new("stool", parts, Some(Hierarchy::chain(n)))
    }

    const CORNERS: [(f64, f64); 4] = [(-0.25, -0.25), (0.25, -0.25), (-0.25, 0.25), (0.25, 0.25)];

    #[test]
    fn a_new_part_on_the_input_need_only_stand_as_its_source_does() {
        let leg = |x: f64, z: f64| Obb::axis_aligned(Vec3::new(x, 0.25, z), Vec3::new(0.06, 0.5, 0.06));
        let with = |s: &Shape, b: Obb| {
            let mut out = s.clone();
            out.parts.push(Part::from_obb(b));
            out.hierarchy = Some(Hierarchy::chain(out.parts.len()));
            out
        };
        let s = stool(&CORNERS[..3]);
        let source = s.parts[1].obb;
        // Under the seat, as the leg it mirrors: fine; off in the air: floats.
        assert!(!new_part_floats(&with(&s, leg(0.25, 0.25)), &source, 4));
        assert!(new_part_floats(&with(&s, leg(2.0, 2.0)), &source, 4));
        // A leg placed away from the seat (its source was put elsewhere) may have a partner
        // that touches nothing either; the shape's floating count would refuse it.
        let mut apart = s.clone();
        apart.parts[1].obb.center += Vec3::new(3.0, 0.0, 0.0);
        let lone = apart.parts[1].obb;
        let mirrored = with(
            &apart,
            Obb::axis_aligned(lone.center + Vec3::new(0.0, 0.0, 0.5), lone.lengths),
        );
        assert!(!new_part_floats(&mirrored, &lone, 4));
        assert!(floating_boxes(&mirrored) > floating_boxes(&apart));
    }

    #[test]
    fn below_eta_one_a_missing_leg_comes_back_and_at_one_it_does_not() {
        let oracle = Oracle {
            truth: stool(&CORNERS).boxes(),
        };
        let input = stool(&CORNERS[..3]);
        let opts = ComposeOptions {
            eta_threshold: 0.7,
            single_source: true,
            ..ComposeOptions::default()
        };
        let out = compose(&oracle, &input, &opts).unwrap();
        assert_eq!(out.shape.placed_boxes().len(), 5, "{:?}", out.changes);
        assert_eq!(out.added.len(), 1);
        let new = out.shape.parts[out.added[0]].obb;
        assert!(new.corner_distance(&stool(&CORNERS).parts[4].obb) < 1e-6);
        assert!(out.removed.is_empty());
        assert_eq!(out.changes.len(), 1);
        assert!(
            matches!(&out.changes[0], Change::Added { symmetry, .. } if symmetry.contains("reflect")),
            "{:?}",
            out.changes
        );
        let exact = compose(
            &oracle,
            &input,
            &ComposeOptions {
                eta_threshold: 1.0,
                ..opts.clone()
            },
        )
        .unwrap();
        assert_eq!(exact.shape.placed_boxes().len(), 4);
        assert!(exact.changes.is_empty());
    }

    #[test]
    fn below_eta_one_a_duplicated_part_is_removed() {
        let oracle = Oracle {
            truth: stool(&CORNERS).boxes(),
        };
        let mut input = stool(&CORNERS);
        let mut dup = input.parts[0].clone();
        dup.obb.center += Vec3::new(0.03, 0.0, 0.01);
        input.parts.push(dup);
        input.hierarchy = Some(Hierarchy::chain(6));
        let opts = ComposeOptions {
            eta_threshold: 0.7,
            synthesis_candidates: 0,
            ..ComposeOptions::default()
        };
        let out = compose(&oracle, &input, &opts).unwrap();
        assert_eq!(out.shape.placed_boxes().len(), 5, "{:?}", out.changes);
        assert_eq!(out.removed.len(), 1);
        assert!(out.removed[0].obb.corner_distance(&stool(&CORNERS).parts[0].obb) < 0.1);
        assert!(out.added.is_empty());
        // Without structural edits nothing asks for the removal.
        let plain = compose(
            &oracle,
            &input,
            &ComposeOptions {
                structural_edits: false,
                ..opts.clone()
            },
        )
        .unwrap();
        assert_eq!(plain.shape.placed_boxes().len(), 6);
    }

    #[test]
    fn once_attached_an_adjustment_that_tips_a_standing_shape_over_is_refused() {
        // A small foot, a post and a top slab; the layout has the slab far to one side, so the
        // adjustment (halfway there) leaves it on the post's end but past the foot's edge.
        let b = |c: [f64; 3], l: [f64; 3]| Obb::axis_aligned(c.into(), l.into());
        let foot = b([0.0, 0.05, 0.0], [0.4, 0.1, 1.0]);
        let post = b([0.0, 0.55, 0.0], [0.1, 0.9, 0.1]);
        let slab = b([0.0, 1.05, 0.0], [1.0, 0.1, 1.0]);
        let far = slab.translated(&Vec3::new(0.9, 0.0, 0.0));
        let shape = Shape::new(
            "stand",
            [foot, post, slab].iter().map(|&o| Part::from_obb(o)).collect(),
            Some(Hierarchy::chain(3)),
        );
        let model = Oracle {
            truth: vec![foot, post, far],
        };
        let g = super::super::energy::EnergyWeights::default().ground_tolerance;
        assert!(stands(&shape, g));
        let opts = ComposeOptions {
            energy: super::super::energy::EnergyWeights::prior_only(),
            ..Default::default()
        };
        let before = total_energy(&model, &shape, &opts.energy).unwrap().1;
        // Without attachment the adjustment is kept, and it tips the shape over.
        let mut free = shape.clone();
        adjust_step(&model, &mut free, before, &opts, true).unwrap();
        assert!(
            (free.parts[2].obb.center.x - 0.45).abs() < 1e-9,
            "{:?}",
            free.parts[2].obb
        );
        assert!(!stands(&free, g));
        assert_eq!(floating_boxes(&free), 0);
        // With the sources attached it is refused.
        let attached = ComposeOptions {
            attachment: Some(super::super::attach::Attachment {
                seams: vec![],
                source_of: Default::default(),
                options: Default::default(),
            }),
            ..opts
        };
        let mut kept = shape.clone();
        let (_, energy) = adjust_step(&model, &mut kept, before, &attached, true).unwrap();
        assert_eq!(kept.parts[2].obb, slab);
        assert_eq!(energy, before);
    }

    /// The oracle's adjustment with its node errors negated: moving towards the layout costs.
    struct Sinker(Oracle);
    impl NodeScorer for Sinker {
        fn node_errors(&self, boxes: &[Obb], hs: &[Hierarchy]) -> Result<Vec<Vec<f64>>> {
            let e = self.0.node_errors(boxes, hs)?;
            Ok(e.into_iter()
                .map(|v| v.into_iter().map(|x| -x).collect())
                .collect())
        }
    }
    impl CompositionModel for Sinker {
        fn adjust(&self, boxes: &[Obb], h: &Hierarchy) -> Result<Adjustment> {
            self.0.adjust(boxes, h)
        }
        fn synthesize(&self, boxes: &[Obb], h: &Hierarchy, node: NodeId) -> Result<Substructure> {
            self.0.synthesize(boxes, h, node)
        }
    }

    #[test]
    fn the_contact_term_can_refuse_an_adjustment_but_not_carry_one() {
        let cube = |x: f64| Obb::axis_aligned(Vec3::new(x, 0.0, 0.0), Vec3::repeat(1.0));
        let row = |xs: &[f64]| {
            Shape::new(
                "row",
                xs.iter().map(|&x| Part::from_obb(cube(x))).collect(),
                Some(Hierarchy::chain(xs.len())),
            )
        };
        let opts = |contact: f64| ComposeOptions {
            energy: super::super::energy::EnergyWeights {
                detachment: 0.0,
                support: 0.0,
                contact,
                ..Default::default()
            },
            keep_contact: false,
            ..Default::default()
        };
        let step = |model: &dyn CompositionModel, shape: &Shape, o: &ComposeOptions| {
            let mut s = shape.clone();
            let before = total_energy(model, &s, &o.energy).unwrap().1;
            adjust_step(model, &mut s, before, o, true).unwrap();
            s.parts[2].obb.center.x
        };
        // The third cube, 0.3 off the second, is moved halfway to a layout where it overlaps
        // it: it then touches it. Where that lowers the prior, it is kept, with the contact
        // term or without; where it raises the prior, the pair it gains does not carry it.
        let apart = row(&[0.0, 1.0, 2.3]);
        let layout = vec![cube(0.0), cube(1.0), cube(1.7)];
        let oracle = Oracle {
            truth: layout.clone(),
        };
        assert!((step(&oracle, &apart, &opts(10.0)) - 2.0).abs() < 1e-9);
        assert!((step(&oracle, &apart, &opts(0.0)) - 2.0).abs() < 1e-9);
        let sinker = Sinker(Oracle { truth: layout });
        let full = |s: &Shape| total_energy(&sinker, s, &opts(10.0).energy).unwrap().1;
        assert!(
            full(&row(&[0.0, 1.0, 2.0])) < full(&apart),
            "the full energy alone would take it"
        );
        assert_eq!(step(&sinker, &apart, &opts(10.0)), 2.3);
        // The third cube touching the second, moved halfway to a layout 0.4 away: the prior
        // falls a little, the pair comes apart, and with the contact term it is refused.
        let touching = row(&[0.0, 1.0, 2.0]);
        let oracle = Oracle {
            truth: vec![cube(0.0), cube(1.0), cube(2.4)],
        };
        assert!((step(&oracle, &touching, &opts(0.0)) - 2.2).abs() < 1e-9);
        assert_eq!(step(&oracle, &touching, &opts(10.0)), 2.0);
    }

    #[test]
    fn floating_boxes_counts_boxes_outside_the_largest_contact_group() {
        let touching = |x: f64| Obb::axis_aligned(Vec3::new(x, 0.0, 0.0), Vec3::new(1.0, 1.0, 1.0));
        let parts = [touching(0.0), touching(1.0), touching(2.0), touching(6.0)]
            .iter()
            .map(|&b| Part::from_obb(b))
            .collect();
        let mut shape = Shape::new("s", parts, Some(Hierarchy::chain(4)));
        assert_eq!(floating_boxes(&shape), 1);
        shape.parts[3].obb = touching(3.0);
        assert_eq!(floating_boxes(&shape), 0);
    }

    #[test]
    fn synthesis_candidates_respect_size_copies_and_order() {
        // adj(adj(adj(0, 1), 2), sym(leaf 3, copies [4])), errors rising with the node id.
        let mut h = Hierarchy::chain(3);
        let l3 = h.push(Node::Leaf { part: 3 });
        let s = h.push(Node::Sym {
            child: l3,
            symmetry: refl(Vec3::x()),
            copies: vec![4],
        });
        h.root = h.push(Node::Adj {
            left: h.root,
            right: s,
        });
        h.validate(5).unwrap();
        let etas: Vec<f64> = (0..h.nodes.len()).map(|i| 0.5 + 0.05 * i as f64).collect();
        let opts = ComposeOptions {
            eta_threshold: 0.5,
            synthesis_candidates: 10,
            ..Default::default()
        };
        // Internal non-root nodes: adj(0,1) = 2, adj(.., 2) = 4, sym = 6; largest eta first.
        assert_eq!(synthesis_candidates(&h, &etas, &opts), vec![6, 4, 2]);
        let small = ComposeOptions {
            synthesis_max_parts: 2,
            synthesis_candidates: 1,
            ..opts.clone()
        };
        assert_eq!(synthesis_candidates(&h, &etas, &small), vec![6]);
        // Nothing under a group with explicit copies: the group over adj(0, 1) shields it.
        let mut g = Hierarchy::chain(2);
        let s = g.push(Node::Sym {
            child: g.root,
            symmetry: refl(Vec3::x()),
            copies: vec![2, 3],
        });
        let l4 = g.push(Node::Leaf { part: 4 });
        g.root = g.push(Node::Adj { left: s, right: l4 });
        g.validate(5).unwrap();
        let etas = vec![0.9; g.nodes.len()];
        assert_eq!(synthesis_candidates(&g, &etas, &opts), vec![s]);
    }

    #[test]
    fn eta_grows_with_error_and_depth() {
        let h = Hierarchy::chain(4); // depths: root 0, then 1, 2 (internal); leaves deeper
        let errors: Vec<f64> = (0..h.nodes.len()).map(|i| i as f64).collect();
        let e = eta(&h, &errors, 0.3);
        assert_eq!(e[h.root], 0.0);
        assert_eq!(e[0], 0.0, "leaves have no eta");
        // Node 2 = adj(0, 1): depth 2 of 3, error 2 of the largest internal error 6 (the root).
        let d_max: f64 = 3.0;
        let e_max = errors[h.root];
        assert!((e[2] - (2.0 / e_max).powf(0.3) * (2.0 / d_max).powf(0.7)).abs() < 1e-12);
        // eta never exceeds 1: eta_T = 1 is exact composition.
        let exact = ComposeOptions {
            eta_threshold: 1.0,
            ..Default::default()
        };
        assert!(synthesis_candidates(&h, &e, &exact).is_empty());
        assert!(e.iter().all(|&x| x <= 1.0));
    }

    #[test]
    fn composition_converges_to_the_layout_and_keeps_parts() {
        let truth = vec![unit(0.0, 0.0), unit(1.0, 0.0), unit(0.0, 1.0), unit(1.0, 1.0)];
        let noisy: Vec<Obb> = truth
            .iter()
            .enumerate()
            .map(|(i, b)| b.translated(&Vec3::new(0.15 * i as f64 - 0.2, 0.1, 0.05)))
            .collect();
        let shape = Shape::new(
            "in",
            noisy.iter().map(|&b| Part::from_obb(b)).collect(),
            Some(Hierarchy::chain(4)),
        );
        let model = Oracle { truth: truth.clone() };
        // The layout's boxes stand apart: the prior alone judges it.
        let opts = ComposeOptions {
            eta_threshold: 1.0,
            energy: super::super::energy::EnergyWeights::prior_only(),
            ..Default::default()
        };
        let out = compose(&model, &shape, &opts).unwrap();
        assert_eq!(out.shape.parts.len(), 4);
        assert!(out.added.is_empty() && out.removed.is_empty());
        let before = merge_error(&noisy, &truth);
        let after = merge_error(&out.shape.boxes(), &truth);
        assert!(after < 0.01 * before, "{before} -> {after}");
        for w in out.log.windows(2) {
            assert!(w[1].energy <= w[0].energy + 1e-12);
        }
        assert!(out.log.len() >= 3);
        assert_eq!(out.shape.parts[2].provenance.as_ref().unwrap().part, 2);
    }

    fn refl(n: Vec3) -> Symmetry {
        Symmetry::Reflect {
            normal: n,
            point: Vec3::zeros(),
        }
    }

    /// Seat 0 and four legs as sym_z(sym_x(leg 1, [2]), [3, 4]); legs have meshes.
    fn four_legs() -> Shape {
        let leg = |x: f64, z: f64| Obb::axis_aligned(Vec3::new(x, -0.3, z), Vec3::new(0.05, 0.4, 0.06));
        let mut parts: Vec<Part> = [
            Obb::axis_aligned(Vec3::zeros(), Vec3::new(1.0, 0.1, 1.0)),
            leg(0.4, 0.3),
            leg(-0.4, 0.3),
            leg(0.4, -0.3),
            leg(-0.4, -0.3),
        ]
        .iter()
        .map(|&b| Part::from_obb(b))
        .collect();
        for (i, p) in parts.iter_mut().enumerate().skip(1) {
            p.mesh = Some(format!("leg{i}.obj"));
        }
        let h = Hierarchy {
            root: 4,
            nodes: vec![
                Node::Leaf { part: 1 },
                Node::Sym {
                    child: 0,
                    symmetry: refl(Vec3::x()),
                    copies: vec![2],
                },
                Node::Sym {
                    child: 1,
                    symmetry: refl(Vec3::z()),
                    copies: vec![3, 4],
                },
                Node::Leaf { part: 0 },
                Node::Adj { left: 3, right: 2 },
            ],
        };
        let s = Shape::new("legs", parts, Some(h));
        s.validate().unwrap();
        s
    }

    #[test]
    fn adjustment_regenerates_nested_copies() {
        let mut s = four_legs();
        let moved = Obb::axis_aligned(Vec3::new(0.35, -0.25, 0.2), Vec3::new(0.04, 0.5, 0.05));
        let mut symmetries = vec![None; 5];
        // The outer plane moves to z = 0.1; the inner group is unchanged.
        symmetries[2] = Some(Symmetry::Reflect {
            normal: Vec3::z(),
            point: Vec3::new(0.0, 0.0, 0.1),
        });
        let adj = Adjustment {
            boxes: vec![None, Some(moved), None, None, None],
            symmetries,
        };
        apply_adjustment(&mut s, &adj).unwrap();
        let c = |i: usize| s.parts[i].obb.center;
        assert!((c(1) - Vec3::new(0.35, -0.25, 0.2)).norm() < 1e-12);
        assert!((c(2) - Vec3::new(-0.35, -0.25, 0.2)).norm() < 1e-12);
        assert!((c(3) - Vec3::new(0.35, -0.25, 0.0)).norm() < 1e-12);
        assert!((c(4) - Vec3::new(-0.35, -0.25, 0.0)).norm() < 1e-12);
        for i in 2..5 {
            assert!((s.parts[i].obb.lengths - moved.lengths).norm() < 1e-12);
        }
        s.validate().unwrap();
    }

    #[test]
    fn splice_makes_nested_implied_instances_explicit() {
        let mut s = four_legs();
        // Synthesis returns GRASS-style legs: one box, implied x then z reflections.
        let mut hierarchy = Hierarchy::leaf(0);
        let inner = hierarchy.push(Node::Sym {
            child: 0,
            symmetry: refl(Vec3::x()),
            copies: vec![],
        });
        hierarchy.root = hierarchy.push(Node::Sym {
            child: inner,
            symmetry: refl(Vec3::z()),
            copies: vec![],
        });
        let leg = Obb::axis_aligned(Vec3::new(0.41, -0.3, 0.3), Vec3::new(0.05, 0.4, 0.06));
        let sub = Substructure {
            boxes: vec![leg],
            hierarchy,
        };
        let (removed, added) = splice_substructure(&mut s, 2, &sub, 0.1).unwrap();
        // All four legs were matched: meshes kept, nothing added or removed.
        assert!(removed.is_empty() && added.is_empty(), "{removed:?} {added:?}");
        assert_eq!(s.parts.len(), 5);
        assert_eq!(s.parts.iter().filter(|p| p.mesh.is_some()).count(), 4);
        let h = s.hierarchy.as_ref().unwrap();
        let outer = (0..h.nodes.len())
            .find(|&id| h.sym_instances(id).len() == 2)
            .unwrap();
        for (k, g, c) in h.sym_instances(outer) {
            let Node::Sym { symmetry, .. } = h.nodes[outer] else {
                unreachable!()
            };
            assert!(
                symmetry
                    .apply(&s.parts[g].obb, k)
                    .corner_distance(&s.parts[c].obb)
                    < 1e-12
            );
        }
        // Each leg sits where its mesh was (x moved by 0.01 outward at most).
        for p in &s.parts[1..] {
            let i: usize = p.mesh.as_ref().unwrap()[3..4].parse().unwrap();
            let was = four_legs().parts[i].obb.center;
            assert!((p.obb.center - was).norm() <= 0.01 + 1e-12, "{i}");
        }
        assert_eq!(s.placed_boxes().len(), 5);
    }

    #[test]
    fn splice_matches_parts_and_reports_added_and_removed() {
        let truth = vec![unit(0.0, 0.0), unit(1.0, 0.0), unit(0.0, 1.0), unit(1.0, 1.0)];
        let model = Oracle { truth: truth.clone() };
        // Three parts; node 2 = adj(0, 1) is replaced by the two layout boxes at y = 1.
        let mut parts: Vec<Part> = [unit(0.0, 1.05), unit(5.0, 5.0), unit(1.0, 0.0)]
            .iter()
            .map(|&b| Part::from_obb(b))
            .collect();
        parts[0].mesh = Some("keep.obj".into());
        let mut shape = Shape::new("s", parts, Some(Hierarchy::chain(3)));
        let h = shape.hierarchy.clone().unwrap();
        let sub = model.synthesize(&shape.boxes(), &h, 2).unwrap();
        let (removed, added) = splice_substructure(&mut shape, 2, &sub, 0.5).unwrap();
        assert_eq!(shape.parts.len(), 3);
        assert_eq!(removed.len(), 1);
        assert!((removed[0].obb.center - Vec3::new(5.0, 5.0, 0.0)).norm() < 1e-12);
        assert_eq!(added.len(), 1);
        // The part near (0, 1) kept its mesh and moved onto the synthesised box.
        let kept = shape.parts.iter().find(|p| p.mesh.is_some()).unwrap();
        assert!((kept.obb.center - Vec3::new(0.0, 1.0, 0.0)).norm() < 1e-12);
        shape.validate().unwrap();
    }
}
