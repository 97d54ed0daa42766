//! One StructMerge trial: a test shape's two part groups, noised and pulled apart (and
//! optionally missing a part or carrying a redundant one), merged by a method, and scored
//! against the ground truth.

use super::assembly::{box_assembly_scores, AssemblyOptions, AssemblyScores};
use super::structmerge::{box_error, perturb_box, random_direction, Case};
use crate::compose::init::{assemble, Source};
use crate::compose::optimize::{compose, ComposeOptions, CompositionModel};
use crate::error::{Error, Result};
use crate::geom::Vec3;
use crate::io::dataset::stable_hash;
use crate::structure::induced_hierarchy;
use crate::structure::{Node, Part, Provenance, Shape};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use std::collections::HashMap;

/// How the input is corrupted beyond noise and displacement.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Flex {
    /// All parts present once (exact composition).
    Exact,
    /// One part left out of the input.
    Missing(Pick),
    /// One part present twice (a slightly shifted duplicate).
    Redundant(Pick),
}

/// Which part a flexible case removes or duplicates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Pick {
    /// A part drawn at random.
    Random,
    /// The part reaching lowest along the up axis (y): a leg on chairs.
    Lowest,
    /// The part reaching highest: the back on chairs.
    Highest,
}

impl Flex {
    /// Short name for tables and file names: `exact`, `missing-<pick>` or `redundant-<pick>`.
    pub fn name(&self) -> String {
        match self {
            Flex::Exact => "exact".into(),
            Flex::Missing(p) => format!("missing-{}", p.name()),
            Flex::Redundant(p) => format!("redundant-{}", p.name()),
        }
    }
}

impl Pick {
    /// Short name: `random`, `lowest` or `highest`.
    pub fn name(&self) -> &'static str {
        match self {
            Pick::Random => "random",
            Pick::Lowest => "lowest",
            Pick::Highest => "highest",
        }
    }
}

/// The corruption of one trial.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Setting {
    /// Gaussian noise on the box parameters, relative to the shape diagonal.
    pub noise: f64,
    /// Distance group b is moved away from group a, relative to the shape diagonal.
    pub distance: f64,
    /// Whether a part is left out or duplicated.
    pub flex: Flex,
}

/// A trial's input and the ground truth in the same frame. Every input part's provenance names
/// the truth part it stands for (`provenance.shape == truth.id`); a redundant duplicate has
/// provenance shape `"<id>#duplicate"`.
#[derive(Debug, Clone)]
pub struct Prepared {
    /// The corrupted input the method merges, id `<shape>+<shape>`.
    pub input: Shape,
    /// The uncorrupted assembly of the two groups (group a's parts first), with the shape's id;
    /// for flexible settings its implied symmetry instances are parts of their own.
    pub truth: Shape,
}

impl Prepared {
    /// Index in `truth.parts` of the truth part a provenance names (the truth lists group a's
    /// parts first, so a provenance's part number is not a truth index).
    pub fn truth_part(&self, provenance: &Provenance) -> Option<usize> {
        if provenance.shape != self.truth.id {
            return None;
        }
        self.truth
            .parts
            .iter()
            .position(|t| t.provenance.as_ref().is_some_and(|q| q.part == provenance.part))
    }

    /// Truth parts no input part stands for: the part a missing case left out.
    pub fn missing_parts(&self) -> Vec<usize> {
        let present: Vec<usize> = self
            .input
            .parts
            .iter()
            .filter_map(|q| q.provenance.as_ref().and_then(|v| self.truth_part(v)))
            .collect();
        (0..self.truth.parts.len())
            .filter(|t| !present.contains(t))
            .collect()
    }
}

/// Builds a trial. For flexible settings the shape's implied symmetry instances are made parts
/// of their own first, so one leg of four can go missing. The random draws depend only on the
/// shape, the case groups, the setting and `seed`, so every method sees the same input.
pub fn prepare(shape: &Shape, case: &Case, setting: &Setting, seed: u64) -> Result<Prepared> {
    let explicit;
    let (shape, case) = if setting.flex == Flex::Exact {
        (shape, case.clone())
    } else {
        // Instances of a group get indices after the original parts; they join the group of
        // their generator.
        let origin;
        (explicit, origin) = shape.with_explicit_instances();
        let in_a: Vec<bool> = (0..shape.parts.len()).map(|p| case.a.contains(&p)).collect();
        let (a, b): (Vec<usize>, Vec<usize>) = (0..explicit.parts.len()).partition(|&p| in_a[origin[p]]);
        (
            &explicit,
            Case {
                shape: case.shape.clone(),
                a,
                b,
            },
        )
    };
    for &p in case.a.iter().chain(&case.b) {
        if p >= shape.parts.len() {
            return Err(Error::invalid(
                format!("StructMerge case of {}", shape.id),
                format!(
                    "part {p} does not exist (the shape has {} parts)",
                    shape.parts.len()
                ),
            ));
        }
    }
    let sources = [
        Source {
            shape,
            parts: Some(case.a.clone()),
            offset: Vec3::zeros(),
            scale: 1.0,
            rotation: nalgebra::Matrix3::identity(),
        },
        Source {
            shape,
            parts: Some(case.b.clone()),
            offset: Vec3::zeros(),
            scale: 1.0,
            rotation: nalgebra::Matrix3::identity(),
        },
    ];
    let assembly = assemble(&sources)?;
    let mut truth = assembly.shape;
    truth.id = shape.id.clone();
    let mut key = format!("{}|{:?}|{:?}|{:?}", shape.id, case.a, case.b, setting.flex).into_bytes();
    key.extend(setting.noise.to_le_bytes());
    key.extend(setting.distance.to_le_bytes());
    let mut rng = ChaCha8Rng::seed_from_u64(stable_hash(&key, seed));
    let scale = truth.diagonal();
    let mut input = truth.clone();
    input.id = format!("{}+{}", shape.id, shape.id);
    for part in &mut input.parts {
        part.obb = perturb_box(&part.obb, setting.noise, scale, &mut rng);
    }
    // Group b moves away as a whole, its symmetry groups with it.
    let shift = random_direction(&mut rng) * (setting.distance * scale);
    let in_b: Vec<bool> = assembly.source_of.iter().map(|&s| s == 1).collect();
    for (part, &b) in input.parts.iter_mut().zip(&in_b) {
        if b {
            part.obb.center += shift;
        }
    }
    input
        .hierarchy
        .as_mut()
        .expect("assembled shapes have a hierarchy")
        .translate_groups(&|p| in_b[p], &shift);
    // Implied instances follow their (noised, moved) generators; explicit copies keep their own
    // noise, as independent parts would.
    match setting.flex {
        Flex::Exact => {}
        Flex::Missing(pick) => {
            let all: Vec<usize> = (0..truth.parts.len()).collect();
            let victim = pick_part(&truth, pick, &all, &mut rng);
            input = without_part(&input, victim)?;
        }
        Flex::Redundant(pick) => {
            // Only a part with a leaf of its own, outside the generator of a group with
            // explicit copies, can get a sibling (the copies must keep matching).
            let h = input
                .hierarchy
                .as_ref()
                .expect("assembled shapes have a hierarchy");
            let parents = h.parents();
            let leaves: Vec<usize> = (0..h.nodes.len())
                .filter_map(|id| match h.nodes[id] {
                    Node::Leaf { part } if !h.under_explicit_copies(&parents, id) => Some(part),
                    _ => None,
                })
                .collect();
            if leaves.is_empty() {
                return Err(Error::invalid(
                    format!("StructMerge case of {}", shape.id),
                    "no part can be duplicated",
                ));
            }
            let original = pick_part(&truth, pick, &leaves, &mut rng);
            input = with_duplicate(&input, original, 0.03 * scale, &mut rng)?;
        }
    }
    input.validate()?;
    Ok(Prepared { input, truth })
}

/// A part among `candidates` (not empty).
fn pick_part(truth: &Shape, pick: Pick, candidates: &[usize], rng: &mut impl Rng) -> usize {
    let reach = |p: usize, up: bool| {
        let ys = truth.parts[p].obb.corners().map(|c| c.y);
        if up {
            ys.iter().copied().fold(f64::MIN, f64::max)
        } else {
            -ys.iter().copied().fold(f64::MAX, f64::min)
        }
    };
    let c = candidates.iter().copied();
    match pick {
        Pick::Random => candidates[rng.random_range(0..candidates.len())],
        Pick::Lowest => c
            .max_by(|&a, &b| reach(a, false).total_cmp(&reach(b, false)))
            .unwrap_or(0),
        Pick::Highest => c
            .max_by(|&a, &b| reach(a, true).total_cmp(&reach(b, true)))
            .unwrap_or(0),
    }
}

/// The input without part `victim`; the hierarchy is the one induced by the other parts.
fn without_part(input: &Shape, victim: usize) -> Result<Shape> {
    let keep: Vec<usize> = (0..input.parts.len()).filter(|&p| p != victim).collect();
    let h = input
        .hierarchy
        .as_ref()
        .expect("assembled shapes have a hierarchy");
    let hierarchy = induced_hierarchy(h, &keep)
        .ok_or_else(|| Error::invalid(format!("shape {}", input.id), "no parts left"))?;
    let mut out = Shape::new(
        input.id.clone(),
        keep.iter().map(|&p| input.parts[p].clone()).collect(),
        Some(hierarchy),
    );
    out.category = input.category.clone();
    Ok(out)
}

/// The input plus a copy of part `original`, shifted by `offset` in a random direction and
/// made a sibling of the original's leaf.
fn with_duplicate(input: &Shape, original: usize, offset: f64, rng: &mut impl Rng) -> Result<Shape> {
    let mut out = input.clone();
    let mut dup: Part = input.parts[original].clone();
    dup.obb.center += random_direction(rng) * offset;
    let truth_id = dup
        .provenance
        .as_ref()
        .map(|p| p.shape.clone())
        .unwrap_or_default();
    let part = dup.provenance.as_ref().map_or(original, |p| p.part);
    dup.provenance = Some(Provenance {
        shape: format!("{truth_id}#duplicate"),
        part,
    });
    out.parts.push(dup);
    let new = out.parts.len() - 1;
    let h = out.hierarchy.as_mut().expect("assembled shapes have a hierarchy");
    let leaf = h
        .nodes
        .iter()
        .position(|n| matches!(n, Node::Leaf { part } if *part == original))
        .ok_or_else(|| Error::invalid(format!("shape {}", input.id), "part without a leaf"))?;
    let moved = h.push(Node::Leaf { part: original });
    let extra = h.push(Node::Leaf { part: new });
    h.nodes[leaf] = Node::Adj {
        left: moved,
        right: extra,
    };
    out.validate()?;
    Ok(out)
}

/// How close an output is to the ground truth.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct MergeScore {
    /// Sum of squared L2 distances of corresponding box parameter vectors (12 numbers each),
    /// plus the charge of unmatched boxes (see [`score`]).
    pub error: f64,
    /// Boxes of the truth (symmetry instances included).
    pub truth_boxes: usize,
    /// Boxes of the output (symmetry instances included).
    pub output_boxes: usize,
    /// Truth boxes with no output box (after matching leftovers).
    pub missing: usize,
    /// Output boxes with no truth box.
    pub extra: usize,
}

/// Which output box stands for which truth box (placed boxes, symmetry instances included):
/// the correspondence [`score`] describes, shared with the assembly metrics
/// ([`crate::bench::assembly`]).
#[derive(Debug, Clone)]
pub struct BoxMatching {
    /// The truth's placed boxes.
    pub truth_boxes: Vec<crate::structure::PlacedBox>,
    /// The output's placed boxes.
    pub output_boxes: Vec<crate::structure::PlacedBox>,
    /// For each truth box, the output box matched to it.
    pub truth_match: Vec<Option<usize>>,
    /// For each output box, the truth box matched to it.
    pub output_match: Vec<Option<usize>>,
}

/// Matches output boxes to truth boxes: by provenance first (an output part taken from truth
/// part p, instance k, stands for truth box (p, k)), then the leftovers greedily by box error.
pub fn match_boxes(output: &Shape, truth: &Shape) -> BoxMatching {
    let truth_boxes = truth.placed_boxes();
    let out_boxes = output.placed_boxes();
    let mut index: HashMap<(usize, u32), usize> = HashMap::new();
    for (i, b) in truth_boxes.iter().enumerate() {
        let p = truth.parts[b.part].provenance.as_ref().map_or(b.part, |p| p.part);
        index.insert((p, b.instance), i);
    }
    let mut truth_match: Vec<Option<usize>> = vec![None; truth_boxes.len()];
    let mut out_match: Vec<Option<usize>> = vec![None; out_boxes.len()];
    for (o, b) in out_boxes.iter().enumerate() {
        let Some(prov) = &output.parts[b.part].provenance else {
            continue;
        };
        if prov.shape != truth.id {
            continue;
        }
        if let Some(&t) = index.get(&(prov.part, b.instance)) {
            if truth_match[t].is_none() {
                truth_match[t] = Some(o);
                out_match[o] = Some(t);
            }
        }
    }
    // Greedy matching of the leftovers.
    let mut pairs = Vec::new();
    for (o, ob) in out_boxes
        .iter()
        .enumerate()
        .filter(|(o, _)| out_match[*o].is_none())
    {
        for (t, tb) in truth_boxes
            .iter()
            .enumerate()
            .filter(|(t, _)| truth_match[*t].is_none())
        {
            pairs.push((box_error(&ob.obb, &tb.obb), o, t));
        }
    }
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
    for (_, o, t) in pairs {
        if out_match[o].is_none() && truth_match[t].is_none() {
            out_match[o] = Some(t);
            truth_match[t] = Some(o);
        }
    }
    BoxMatching {
        truth_boxes,
        output_boxes: out_boxes,
        truth_match,
        output_match: out_match,
    }
}

/// Scores an output against the truth over placed boxes (implied symmetry instances
/// included). Correspondence: an output box whose part descends from truth part p (by
/// provenance) and instance k stands for truth box (p, k). Output boxes without such a
/// counterpart (synthesised, duplicated, instances beyond the truth's count) are then matched
/// greedily by box error to the truth boxes left over. Boxes still unmatched on either side
/// are charged the box error to the nearest box of the other side, so a missing leg costs
/// about as much as a leg in the wrong place, and an extra box near a true one costs little
/// in parameters but shows in `extra`.
pub fn score(output: &Shape, truth: &Shape) -> MergeScore {
    let BoxMatching {
        truth_boxes,
        output_boxes: out_boxes,
        truth_match,
        output_match: out_match,
    } = match_boxes(output, truth);
    let mut error = 0.0;
    let mut missing = 0;
    for (t, m) in truth_match.iter().enumerate() {
        let tb = &truth_boxes[t].obb;
        match m {
            Some(o) => error += box_error(&out_boxes[*o].obb, tb),
            None => {
                missing += 1;
                error += out_boxes
                    .iter()
                    .map(|b| box_error(&b.obb, tb))
                    .fold(f64::INFINITY, f64::min)
                    .min(1e6);
            }
        }
    }
    let mut extra = 0;
    for (o, m) in out_match.iter().enumerate() {
        if m.is_none() {
            extra += 1;
            let ob = &out_boxes[o].obb;
            error += truth_boxes
                .iter()
                .map(|b| box_error(ob, &b.obb))
                .fold(f64::INFINITY, f64::min)
                .min(1e6);
        }
    }
    MergeScore {
        error,
        truth_boxes: truth_boxes.len(),
        output_boxes: out_boxes.len(),
        missing,
        extra,
    }
}

/// What one method made of one trial.
#[derive(Debug, Clone, Serialize)]
pub struct Outcome {
    /// Score of the corrupted input.
    pub input: MergeScore,
    /// Score of the method's output (the input itself for the unadjusted baseline).
    pub output: MergeScore,
    /// Merge error after each iteration (index 0 = the input), padded with the final value up
    /// to `iterations + 1` entries when the composition stopped early.
    pub per_iteration: Vec<f64>,
    /// Parts synthesis added.
    pub parts_added: usize,
    /// Parts synthesis removed.
    pub parts_removed: usize,
    /// The output has the truth's structure back: see [`structure_restored`].
    pub restored: bool,
    /// Wall-clock time of the composition and scoring, in seconds (0 for the baseline).
    pub seconds: f64,
    /// Assembly metrics of the input against the truth ([`crate::bench::assembly`]).
    pub input_assembly: AssemblyScores,
    /// Assembly metrics of the output against the truth.
    pub output_assembly: AssemblyScores,
    /// The output shape (the input itself for the baseline), for saving; not serialised.
    #[serde(skip)]
    pub output_shape: Shape,
    /// The truth the output was scored against, for saving; not serialised.
    #[serde(skip)]
    pub truth_shape: Shape,
}

/// How close (share of the truth diagonal) an added part must come to the missing part's slot,
/// in the output's own frame, to count as put back, at least: the tolerance is the larger of
/// this and the 75th percentile of the kept parts' distances to their own slots (an added part
/// need not be placed better than the composition places the parts it kept).
pub const SLOT_TOLERANCE: f64 = 0.1;

/// Whether a composition gave a flexible trial its structure back: the truth's box count,
/// every truth part still stood for by an input part (an original or its duplicate), and each
/// missing part put back in its slot: an added box whose centre, mapped into the truth's frame
/// by the per-axis scale and shift that best fit the kept parts (composition may narrow or
/// shift a shape as a whole), is nearer the missing part than any other truth part and as
/// close to it as the kept parts are to theirs ([`SlotFrame::slot_of`]). Instances of one
/// symmetry orbit are interchangeable (a swivel base turned by one leg is the same base): a
/// missing orbit member counts as put back when the orbit's kept members and the added boxes
/// fill every slot of the orbit. For an exact trial: nothing lost, nothing swapped.
pub fn structure_restored(p: &Prepared, output: &Shape, added: &[usize]) -> bool {
    if output.placed_boxes().len() != p.truth.placed_boxes().len() {
        return false;
    }
    let stands_for = |part: &Part| stood_for(p, part);
    let missing = p.missing_parts();
    let covered: Vec<usize> = output.parts.iter().filter_map(stands_for).collect();
    if (0..p.truth.parts.len()).any(|t| !missing.contains(&t) && !covered.contains(&t)) {
        return false;
    }
    if missing.is_empty() {
        return true;
    }
    let frame = SlotFrame::fit(p, output);
    missing.iter().all(|&m| {
        let members: Vec<usize> = (0..p.truth.parts.len())
            .filter(|&t| frame.orbit[t] == frame.orbit[m])
            .collect();
        let hit: Vec<usize> = output
            .parts
            .iter()
            .enumerate()
            .filter(|(i, q)| added.contains(i) || stands_for(q).is_some_and(|t| members.contains(&t)))
            .filter_map(|(_, q)| frame.slot_of(&q.obb.center))
            .collect();
        members.iter().all(|t| hit.contains(t))
    })
}

/// The truth part an output part stands for: its own, or its original's for a duplicate.
fn stood_for(p: &Prepared, part: &Part) -> Option<usize> {
    let v = part.provenance.as_ref()?;
    let shape = v.shape.strip_suffix("#duplicate").unwrap_or(&v.shape);
    p.truth_part(&Provenance {
        shape: shape.to_string(),
        part: v.part,
    })
}

/// Orbit of every part of `shape`: parts that are instances of one another under its
/// symmetry groups with explicit copies share an orbit (the lowest part index in it).
pub fn symmetry_orbits(shape: &Shape) -> Vec<usize> {
    let mut orbit: Vec<usize> = (0..shape.parts.len()).collect();
    fn find(o: &mut [usize], x: usize) -> usize {
        let mut r = x;
        while o[r] != r {
            r = o[r];
        }
        o[x] = r;
        r
    }
    if let Some(h) = &shape.hierarchy {
        for node in &h.nodes {
            if let Node::Sym { child, copies, .. } = node {
                let gens = h.all_parts(*child);
                for (i, &c) in copies.iter().enumerate() {
                    let (a, b) = (find(&mut orbit, gens[i % gens.len()]), find(&mut orbit, c));
                    orbit[a.max(b)] = a.min(b);
                }
            }
        }
    }
    (0..orbit.len()).map(|x| find(&mut orbit, x)).collect()
}

/// The output's frame against the truth's: per axis, the least-squares scale and shift that map
/// the truth centres of the parts kept from the input onto their output centres. Members of a
/// symmetry orbit are paired with the orbit's truth slots nearest them (greedily, after a first
/// fit by provenance), so an orbit turned by one step fits as well as one left in place.
#[derive(Debug, Clone)]
pub struct SlotFrame<'a> {
    truth: &'a Shape,
    scale: Vec3,
    truth_mean: Vec3,
    output_mean: Vec3,
    /// Truth part of every kept output part (`None` for added parts), after orbit pairing.
    pub slots: Vec<Option<usize>>,
    /// [`symmetry_orbits`] of the truth.
    pub orbit: Vec<usize>,
    /// How far from its slot a box may stand.
    pub tolerance: f64,
}

impl<'a> SlotFrame<'a> {
    /// Fits the frame of `output` against the truth of `p`: by provenance first, then again
    /// after pairing each symmetry orbit's members with their nearest slots.
    pub fn fit(p: &'a Prepared, output: &Shape) -> Self {
        let mut slots: Vec<Option<usize>> = output.parts.iter().map(|q| stood_for(p, q)).collect();
        let orbit = symmetry_orbits(&p.truth);
        let first = Self::fit_pairs(p, output, &slots, orbit.clone());
        let mut orbits: Vec<usize> = orbit.clone();
        orbits.sort_unstable();
        orbits.dedup();
        for o in orbits {
            let outs: Vec<usize> = (0..slots.len())
                .filter(|&i| slots[i].is_some_and(|t| orbit[t] == o))
                .collect();
            if outs.len() < 2 {
                continue;
            }
            // Every slot of the orbit, a missing member's too: a kept member may stand there.
            let mut free: Vec<usize> = (0..orbit.len()).filter(|&t| orbit[t] == o).collect();
            let mut pairs: Vec<(f64, usize, usize)> = outs
                .iter()
                .flat_map(|&i| {
                    let c = first.to_truth(&output.parts[i].obb.center);
                    free.iter()
                        .map(move |&t| ((p.truth.parts[t].obb.center - c).norm(), i, t))
                        .collect::<Vec<_>>()
                })
                .collect();
            pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
            let mut open = outs.clone();
            for (_, i, t) in pairs {
                if let (Some(a), Some(b)) = (
                    open.iter().position(|&x| x == i),
                    free.iter().position(|&x| x == t),
                ) {
                    slots[i] = Some(t);
                    open.swap_remove(a);
                    free.swap_remove(b);
                }
            }
        }
        Self::fit_pairs(p, output, &slots, orbit)
    }

    fn fit_pairs(p: &'a Prepared, output: &Shape, slots: &[Option<usize>], orbit: Vec<usize>) -> Self {
        let pairs: Vec<(Vec3, Vec3)> = slots
            .iter()
            .zip(&output.parts)
            .filter_map(|(t, q)| t.map(|t| (p.truth.parts[t].obb.center, q.obb.center)))
            .collect();
        let diag = p.truth.diagonal().max(1e-12);
        let n = pairs.len().max(1) as f64;
        let truth_mean = pairs.iter().map(|x| x.0).sum::<Vec3>() / n;
        let output_mean = pairs.iter().map(|x| x.1).sum::<Vec3>() / n;
        let mut scale = Vec3::repeat(1.0);
        for a in 0..3 {
            let var: f64 = pairs.iter().map(|(t, _)| (t[a] - truth_mean[a]).powi(2)).sum();
            if var > 1e-6 * diag * diag * n {
                let cov: f64 = pairs
                    .iter()
                    .map(|(t, o)| (t[a] - truth_mean[a]) * (o[a] - output_mean[a]))
                    .sum();
                scale[a] = (cov / var).clamp(0.25, 4.0);
            }
        }
        let mut frame = SlotFrame {
            truth: &p.truth,
            scale,
            truth_mean,
            output_mean,
            slots: slots.to_vec(),
            orbit,
            tolerance: SLOT_TOLERANCE * diag,
        };
        // As accurately as the kept parts stand in their own slots (their 75th percentile).
        let mut kept: Vec<f64> = pairs
            .iter()
            .map(|(t, o)| (frame.to_truth(o) - t).norm())
            .collect();
        kept.sort_by(f64::total_cmp);
        if let Some(&q) = kept.get((kept.len() * 3) / 4) {
            frame.tolerance = frame.tolerance.max(q);
        }
        frame
    }

    /// An output point mapped into the truth's frame.
    pub fn to_truth(&self, c: &Vec3) -> Vec3 {
        Vec3::from_fn(|a, _| (c[a] - self.output_mean[a]) / self.scale[a] + self.truth_mean[a])
    }

    /// The truth part whose slot an output box centred at `c` stands in: mapped into the
    /// truth's frame, the nearest truth part, if within [`Self::tolerance`].
    pub fn slot_of(&self, c: &Vec3) -> Option<usize> {
        let c = self.to_truth(c);
        let d = |i: usize| (self.truth.parts[i].obb.center - c).norm();
        let nearest = (0..self.truth.parts.len()).min_by(|&x, &y| d(x).total_cmp(&d(y)))?;
        (d(nearest) < self.tolerance).then_some(nearest)
    }

    /// Whether output part `i` (a kept one) stands in its slot: the truth part it stands for,
    /// or after orbit pairing another member of its orbit ([`Self::slots`]).
    pub fn kept_in_slot(&self, output: &Shape, i: usize) -> bool {
        match (self.slots.get(i).copied().flatten(), output.parts.get(i)) {
            (Some(t), Some(q)) => self.slot_of(&q.obb.center) == Some(t),
            _ => false,
        }
    }
}

/// Runs one method on a prepared trial. `model == None` is the "unadjusted input" baseline.
pub fn run_method(
    prepared: &Prepared,
    model: Option<&dyn CompositionModel>,
    options: &ComposeOptions,
) -> Result<Outcome> {
    let t = std::time::Instant::now();
    let input = score(&prepared.input, &prepared.truth);
    let metrics = AssemblyOptions::default();
    let input_assembly = box_assembly_scores(&prepared.input, &prepared.truth, &metrics)?;
    let Some(model) = model else {
        return Ok(Outcome {
            input,
            output: input,
            per_iteration: vec![input.error; options.iterations + 1],
            parts_added: 0,
            parts_removed: 0,
            restored: structure_restored(prepared, &prepared.input, &[]),
            seconds: 0.0,
            input_assembly,
            output_assembly: input_assembly,
            output_shape: prepared.input.clone(),
            truth_shape: prepared.truth.clone(),
        });
    };
    let mut opts = options.clone();
    opts.keep_history = true;
    let c = compose(model, &prepared.input, &opts)?;
    let mut per_iteration = vec![input.error];
    per_iteration.extend(c.history.iter().map(|s| score(s, &prepared.truth).error));
    let output = score(&c.shape, &prepared.truth);
    while per_iteration.len() < options.iterations + 1 {
        per_iteration.push(output.error);
    }
    Ok(Outcome {
        input,
        output,
        per_iteration,
        parts_added: c.added.len(),
        parts_removed: c.removed.len(),
        restored: structure_restored(prepared, &c.shape, &c.added),
        seconds: t.elapsed().as_secs_f64(),
        input_assembly,
        output_assembly: box_assembly_scores(&c.shape, &prepared.truth, &metrics)?,
        output_shape: c.shape,
        truth_shape: prepared.truth.clone(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::{Obb, Symmetry};
    use crate::structure::Hierarchy;

    /// Seat, back and a leg mirrored into two (implied instance).
    fn chair() -> Shape {
        let seat = Obb::axis_aligned(Vec3::new(0.0, 0.5, 0.0), Vec3::new(1.0, 0.1, 1.0));
        let back = Obb::axis_aligned(Vec3::new(0.0, 1.0, -0.45), Vec3::new(1.0, 0.9, 0.1));
        let leg = Obb::axis_aligned(Vec3::new(0.4, 0.2, 0.0), Vec3::new(0.1, 0.5, 0.1));
        let mut h = Hierarchy::chain(2);
        let l = h.push(Node::Leaf { part: 2 });
        let s = h.push(Node::Sym {
            child: l,
            symmetry: Symmetry::Reflect {
                normal: Vec3::x(),
                point: Vec3::zeros(),
            },
            copies: vec![],
        });
        let root = h.push(Node::Adj {
            left: h.root,
            right: s,
        });
        h.root = root;
        let parts = [seat, back, leg].map(Part::from_obb).to_vec();
        Shape::new("c", parts, Some(h))
    }

    fn case() -> Case {
        Case {
            shape: "c".into(),
            a: vec![0, 1],
            b: vec![2],
        }
    }

    /// Neither noise nor displacement.
    fn exact() -> Setting {
        Setting {
            noise: 0.0,
            distance: 0.0,
            flex: Flex::Exact,
        }
    }

    /// The lowest part left out, neither noise nor displacement.
    fn missing_lowest() -> Setting {
        Setting {
            flex: Flex::Missing(Pick::Lowest),
            ..exact()
        }
    }

    #[test]
    fn clean_input_scores_zero_and_noise_costs() {
        let s = chair();
        let exact = exact();
        let p = prepare(&s, &case(), &exact, 1).unwrap();
        let sc = score(&p.input, &p.truth);
        assert_eq!(sc.error, 0.0);
        assert_eq!(
            (sc.truth_boxes, sc.output_boxes, sc.missing, sc.extra),
            (4, 4, 0, 0)
        );
        // Moving group b by 0.5 diagonals moves both leg instances: each costs (0.5 d)^2 in the
        // centre (the reflected copy moves by the mirrored shift, same length).
        let moved = Setting {
            distance: 0.5,
            ..exact
        };
        let p = prepare(&s, &case(), &moved, 1).unwrap();
        let d = p.truth.diagonal();
        let sc = score(&p.input, &p.truth);
        assert!((sc.error - 2.0 * (0.5 * d).powi(2)).abs() < 1e-9, "{}", sc.error);
        // Group a did not move.
        assert_eq!(p.input.parts[0].obb, p.truth.parts[0].obb);
        // Same seed, same input; another seed, another one.
        let again = prepare(&s, &case(), &moved, 1).unwrap();
        assert_eq!(again.input, p.input);
        assert_ne!(prepare(&s, &case(), &moved, 2).unwrap().input, p.input);
    }

    #[test]
    fn missing_and_redundant_parts_are_counted() {
        let s = chair();
        let missing = missing_lowest();
        let p = prepare(&s, &case(), &missing, 1).unwrap();
        // The truth has the leg's mirror as a part of its own; one leg is gone.
        assert_eq!(p.truth.parts.len(), 4);
        assert_eq!(p.input.parts.len(), 3);
        let sc = score(&p.input, &p.truth);
        assert_eq!((sc.missing, sc.extra), (1, 0));
        // The missing leg is charged its distance to the nearest box (the other leg: 0.8 apart).
        assert!((sc.error - 0.64).abs() < 1e-9, "{}", sc.error);

        let redundant = Setting {
            flex: Flex::Redundant(Pick::Highest),
            ..missing
        };
        let p = prepare(&s, &case(), &redundant, 1).unwrap();
        assert_eq!(p.input.parts.len(), 5);
        let dup = p.input.parts.last().unwrap();
        assert_eq!(dup.provenance.as_ref().unwrap().part, 1, "the back is highest");
        let sc = score(&p.input, &p.truth);
        assert_eq!((sc.missing, sc.extra), (0, 1));
        let offset = 0.03 * p.truth.diagonal();
        assert!((sc.error - offset * offset).abs() < 1e-9, "{}", sc.error);
    }

    #[test]
    fn provenance_maps_to_truth_parts_when_group_a_is_not_first() {
        // Group a holds the back and the leg: the truth lists them before the seat, so a
        // provenance's part number (the source index) is not a truth index.
        let s = chair();
        let case = Case {
            shape: "c".into(),
            a: vec![1, 2],
            b: vec![0],
        };
        let missing = missing_lowest();
        let p = prepare(&s, &case, &missing, 1).unwrap();
        let seat = p
            .truth
            .parts
            .iter()
            .position(|t| t.obb.lengths.x == 1.0 && t.obb.lengths.y < 0.2);
        assert_eq!(seat, Some(3));
        for q in &p.input.parts {
            let t = p.truth_part(q.provenance.as_ref().unwrap()).unwrap();
            assert_eq!(p.truth.parts[t].obb, q.obb);
        }
        let gone = p.missing_parts();
        assert_eq!(gone.len(), 1);
        assert_eq!(p.truth.parts[gone[0]].obb.lengths.y, 0.5, "a leg is missing");
        let other = Provenance {
            shape: "another".into(),
            part: 0,
        };
        assert_eq!(p.truth_part(&other), None);
    }

    #[test]
    fn a_missing_part_counts_as_restored_only_in_its_slot() {
        let s = chair();
        let missing = missing_lowest();
        let p = prepare(&s, &case(), &missing, 1).unwrap();
        assert!(!structure_restored(&p, &p.input, &[]), "a leg short");
        let gone = p.truth.parts[p.missing_parts()[0]].obb;
        let with = |obb: Obb| {
            let mut out = p.input.clone();
            out.parts.push(Part::from_obb(obb));
            let n = out.parts.len();
            let h = out.hierarchy.as_mut().unwrap();
            let leaf = h.push(Node::Leaf { part: n - 1 });
            h.root = h.push(Node::Adj {
                left: h.root,
                right: leaf,
            });
            out
        };
        let n = p.input.parts.len();
        assert!(structure_restored(&p, &with(gone), &[n]));
        // The whole output narrowed and moved: the slot is judged in the output's frame.
        let mut narrowed = with(gone);
        for q in &mut narrowed.parts {
            q.obb.center = q.obb.center.component_mul(&Vec3::new(0.6, 0.9, 0.8)) + Vec3::new(0.1, 0.0, 0.0);
        }
        assert!(structure_restored(&p, &narrowed, &[n]));
        // A part in the kept leg's slot, or not reported as added, does not restore it.
        let kept_leg = p.input.parts.iter().find(|q| q.obb.lengths.y == 0.5).unwrap().obb;
        assert!(!structure_restored(&p, &with(kept_leg), &[n]));
        assert!(!structure_restored(&p, &with(gone), &[]));
        // Exact trials: restored when nothing was lost, not when a part was swapped.
        let p = prepare(&s, &case(), &exact(), 1).unwrap();
        assert!(structure_restored(&p, &p.input, &[]));
        let mut swapped = p.input.clone();
        swapped.parts[1].provenance = None;
        assert!(!structure_restored(&p, &swapped, &[1]));
    }

    /// A seat on four legs set round a column (a rotation group with explicit copies: leg 2
    /// generates, legs 3-5 copy), every part with its provenance; the input lacks leg 5.
    fn swivel_trial() -> Prepared {
        let leg = |i: usize| {
            let a = std::f64::consts::FRAC_PI_2 * i as f64;
            Obb::axis_aligned(
                Vec3::new(0.4 * a.cos(), 0.1, 0.4 * a.sin()),
                Vec3::new(0.1, 0.2, 0.1),
            )
        };
        let mut boxes = vec![
            Obb::axis_aligned(Vec3::new(0.0, 0.6, 0.0), Vec3::new(1.0, 0.1, 1.0)),
            Obb::axis_aligned(Vec3::new(0.0, 0.35, 0.0), Vec3::new(0.1, 0.4, 0.1)),
        ];
        boxes.extend((0..4).map(leg));
        let parts: Vec<Part> = boxes
            .iter()
            .enumerate()
            .map(|(i, b)| Part {
                provenance: Some(Provenance {
                    shape: "s".into(),
                    part: i,
                }),
                ..Part::from_obb(*b)
            })
            .collect();
        let mut h = Hierarchy::chain(2);
        let l = h.push(Node::Leaf { part: 2 });
        let g = h.push(Node::Sym {
            child: l,
            symmetry: Symmetry::Rotate {
                axis: Vec3::y(),
                point: Vec3::new(0.0, 0.1, 0.0),
                count: 4,
            },
            copies: vec![3, 4, 5],
        });
        h.root = h.push(Node::Adj {
            left: h.root,
            right: g,
        });
        let truth = Shape::new("s", parts.clone(), Some(h));
        let mut input = Shape::new("s", parts[..5].to_vec(), Some(Hierarchy::chain(5)));
        input.id = "s+s".into();
        Prepared { input, truth }
    }

    #[test]
    fn the_members_of_a_symmetry_orbit_are_interchangeable_slots() {
        let p = swivel_trial();
        assert_eq!(symmetry_orbits(&p.truth), vec![0, 1, 2, 2, 2, 2]);
        assert_eq!(p.missing_parts(), vec![5]);
        let with_leg_at = |slot: usize, turned: bool| {
            let mut out = p.input.clone();
            if turned {
                // The base turned by one leg: kept legs 2, 3, 4 stand in slots 3, 4, 5.
                for i in 2..5 {
                    out.parts[i].obb = p.truth.parts[i + 1].obb;
                }
            }
            out.parts.push(Part::from_obb(p.truth.parts[slot].obb));
            out.hierarchy = Some(Hierarchy::chain(6));
            out
        };
        assert!(structure_restored(&p, &with_leg_at(5, false), &[5]));
        // Turned, the free slot is leg 2's: a new leg there completes the base.
        assert!(structure_restored(&p, &with_leg_at(2, true), &[5]));
        let turned = with_leg_at(2, true);
        let frame = SlotFrame::fit(&p, &turned);
        assert!((2..5).all(|i| frame.kept_in_slot(&turned, i)));
        // A new leg on top of a kept one leaves a slot empty.
        assert!(!structure_restored(&p, &with_leg_at(3, false), &[5]));
        assert!(!structure_restored(&p, &with_leg_at(5, true), &[5]));
        // Not the column's slot either.
        assert!(!structure_restored(&p, &with_leg_at(1, false), &[5]));
    }

    #[test]
    fn output_parts_are_matched_by_provenance_then_by_error() {
        let s = chair();
        let exact = exact();
        let p = prepare(&s, &case(), &exact, 1).unwrap();
        // An output whose seat lost its provenance still matches the seat by box error.
        let mut out = p.input.clone();
        out.parts[0].provenance = None;
        out.parts[0].obb.center.y += 0.1;
        let sc = score(&out, &p.truth);
        assert!((sc.error - 0.01).abs() < 1e-9);
        assert_eq!((sc.missing, sc.extra), (0, 0));
    }
}
