//! Attachment at the seam: each source's parts move as a group (a translation and a scale per
//! world axis about the group's centre) so that where a chosen part touched a part of its own
//! shape that was left out, it now touches the part of another source that takes the left-out
//! part's place (legs cut from under one seat meet the other seat where they met their own,
//! a seat that lost its legs lands on the other chair's legs).
//!
//! Entry points: [`source_seams`] (what [`super::init::assemble`] records for every source),
//! [`attach`] (the solve, run by composition at the start and after every kept adjustment),
//! [`settle`] (floating groups moved to touch, legs grounded) and [`flush_seams`] (parts of one
//! source sunk into another's cut back to meet them, at the end of composition).
//!
//! The solve is a small weighted linear least-squares problem (six unknowns per source, the
//! first source held still), re-linearised a few rounds: each round pairs every seam's
//! left-out part with the most similar box of another source (corner distance, see
//! [`Obb::corner_distance`]), maps the contact point to the same place on that box (in its
//! frame, relative to its size), and down-weights seams whose counterpart is unlike the
//! left-out part or that disagree with the rest (iteratively reweighted least squares).

use crate::geom::contact::{aabb_gap, box_distance, closest_points};
use crate::geom::{Obb, Symmetry, Vec3};
use crate::structure::{Node, Provenance, Shape};
use nalgebra::{DMatrix, DVector, Matrix3};
use serde::Serialize;
use std::collections::HashMap;

/// One place where a part of a source touched another part of the same source, seen from the
/// first: while the first is in the composition and the second is not (left out when the
/// parts were chosen, or removed since), the first should touch whatever takes the second's
/// place.
#[derive(Debug, Clone, PartialEq)]
pub struct Seam {
    /// Index of the source (in the order given to `assemble`).
    pub source: usize,
    /// The part (as its provenance names it, which survives structural edits).
    pub part: Provenance,
    /// Which placed copy of the part (0: its own box; else an implied symmetry instance).
    pub instance: u32,
    /// The part's box as assembled, the reference for its frame's labelling.
    pub part_box: Obb,
    /// The contact point in the part's frame over its half lengths.
    pub on_part: Vec3,
    /// The contact point relative to the part's nearest face (see [`FacePoint`]).
    pub on_part_face: FacePoint,
    /// The neighbour it touched, and which placed copy of it.
    pub lost_part: Provenance,
    /// Which placed copy of the neighbour (0: its own box; else an implied symmetry instance).
    pub lost_instance: u32,
    /// The neighbour's box, placed as its source was in the assembly.
    pub lost: Obb,
    /// Where the contact lies on the left-out box: see [`FacePoint`].
    pub on_lost: FacePoint,
}

/// A point near a box's surface, by the face it is nearest to: the face's axis and side, the
/// point's coordinates along the other two axes over their half lengths, and its distance
/// outside the face (negative inside). Mapped onto another box, the point keeps its place on
/// the face relative to the face's size, and its depth in absolute terms: a leg sunk 1 cm into
/// a thin seat plate sinks 1 cm into a thick cushion, not half way through it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FacePoint {
    /// The box axis (0, 1 or 2) the face is normal to.
    pub axis: usize,
    /// Which of the two faces along `axis`: 1.0 or -1.0.
    pub side: f64,
    /// Coordinates along the other two axes over their half lengths (-1..=1 on the face); 0
    /// along `axis`.
    pub across: Vec3,
    /// Distance outside the face, in world units (negative inside).
    pub depth: f64,
}

impl FacePoint {
    /// The point `p` (world) relative to the face of box `b` that faces `toward` (the other
    /// box's centre: the face its direction leaves through). A point deep inside a thick box
    /// belongs to the face the neighbour touched, not to whichever face happens to be nearer.
    pub fn facing(b: &Obb, p: &Vec3, toward: &Vec3) -> FacePoint {
        let local = b.to_local(p);
        let h = b.half_lengths();
        let dir = b.to_local(toward).component_div(&h.map(|v| v.max(1e-12)));
        let axis = (0..3)
            .max_by(|&i, &j| dir[i].abs().total_cmp(&dir[j].abs()))
            .expect("three axes");
        let side = if dir[axis] < 0.0 { -1.0 } else { 1.0 };
        let across = Vec3::from_fn(|k, _| {
            if k == axis {
                0.0
            } else {
                local[k] / h[k].max(1e-12)
            }
        });
        FacePoint {
            axis,
            side,
            across,
            depth: side * local[axis] - h[axis],
        }
    }

    /// The same place on box `b`'s face (world), however deep the point was.
    pub fn on_surface(&self, b: &Obb) -> Vec3 {
        FacePoint {
            depth: self.depth.max(0.0),
            ..*self
        }
        .on(b)
    }

    /// The same place on box `b` (world).
    pub fn on(&self, b: &Obb) -> Vec3 {
        let h = b.half_lengths();
        let local = Vec3::from_fn(|k, _| {
            if k == self.axis {
                self.side * (h[k] + self.depth).max(0.0)
            } else {
                self.across[k].clamp(-1.0, 1.0) * h[k]
            }
        });
        b.to_world(&local)
    }
}

/// Settings of the solve. Lengths are shares of the shape diagonal.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct AttachOptions {
    /// Boxes of a source this close touched (when the seams are recorded).
    pub contact_tolerance: f64,
    /// Largest change of a source's scale along a world axis (0.4: between 0.6 and 1.4).
    pub scale_limit: f64,
    /// Weight of a squared horizontal scale change against the squared seam residuals.
    pub scale_weight: f64,
    /// Weight of a squared vertical (y) scale change: parts keep their height unless the seams
    /// insist (a seat goes on top of other legs; the legs stay as long).
    pub vertical_scale_weight: f64,
    /// Weight of a squared translation (per unit diagonal).
    pub translation_weight: f64,
    /// Weight of lining up the mirror planes that two sources share.
    pub plane_weight: f64,
    /// Weight of a squared turn about the up axis (radians).
    pub yaw_weight: f64,
    /// Largest turn about the up axis (radians).
    pub yaw_limit: f64,
    /// A counterpart whose shape (its corners with the centres put together) is this far from
    /// the left-out part's counts half.
    pub shape_width: f64,
    /// A counterpart whose centre is this far from the left-out part's counts half.
    pub position_width: f64,
    /// A seam whose residual is this large after a round counts half in the next.
    pub robust_width: f64,
    /// Re-linearisations (counterparts and weights are recomputed every round).
    pub rounds: usize,
    /// Parts that were sunk into each other in their source meet face to face (rather than
    /// as deep as they were): less interpenetration across sources.
    pub surface_contact: bool,
    /// Legs whose foot stops at most this far above the floor (the lowest point of the shape)
    /// are stretched down to it when the shape does not stand ([`ground`]); 0: never.
    pub ground_reach: f64,
    /// Corners this close to the lowest point rest on the ground (relative to the diagonal).
    pub ground_tolerance: f64,
    /// Groups of boxes floating at most this far (relative to the diagonal) from the rest of
    /// the shape are moved to touch it ([`reattach`]); 0: never.
    pub reattach_gap: f64,
    /// At the end of composition, parts of one source shape sunk into a larger part of
    /// another are cut back to meet it face to face ([`flush_seams`]).
    pub flush_seams: bool,
}

impl Default for AttachOptions {
    fn default() -> Self {
        AttachOptions {
            contact_tolerance: 0.02,
            scale_limit: 0.4,
            scale_weight: 0.02,
            vertical_scale_weight: 0.2,
            translation_weight: 1e-3,
            plane_weight: 10.0,
            yaw_weight: 0.05,
            yaw_limit: std::f64::consts::FRAC_PI_4,
            shape_width: 0.08,
            position_width: 0.25,
            robust_width: 0.06,
            rounds: 4,
            surface_contact: true,
            ground_reach: 0.2,
            ground_tolerance: 0.03,
            reattach_gap: 0.25,
            flush_seams: true,
        }
    }
}

/// What composition needs to attach sources: the seams (the contacts within each source
/// that involve a chosen part), and which source each input part came from.
#[derive(Debug, Clone, Default)]
pub struct Attachment {
    /// The seams of every source ([`source_seams`]).
    pub seams: Vec<Seam>,
    /// The source of every input part, by provenance.
    pub source_of: HashMap<Provenance, usize>,
    /// Settings of the solve.
    pub options: AttachOptions,
}

/// Motion given to one source.
#[derive(Debug, Clone, Serialize)]
pub struct SourceMotion {
    /// Index of the source (in the order given to `assemble`).
    pub source: usize,
    /// Translation, relative to the shape diagonal.
    pub translation: [f64; 3],
    /// Scale along the world axes (about the source's centre).
    pub scale: [f64; 3],
    /// Turn about the up axis (through the source's centre), degrees.
    pub yaw_degrees: f64,
}

/// What one solve did.
#[derive(Debug, Clone, Default, Serialize)]
pub struct AttachReport {
    /// Seams recorded for the shape, matched or not.
    pub seams: usize,
    /// Seams whose part and a counterpart were found.
    pub matched: usize,
    /// Mean distance between the seam points and their targets, relative to the diagonal.
    pub residual_before: f64,
    /// The same mean after the solve.
    pub residual_after: f64,
    /// Motion of every source but the anchor (the lowest-numbered source, held still).
    pub motions: Vec<SourceMotion>,
    /// Whether composition kept the attached placement (it keeps whichever of attached,
    /// only settled, or as given has the lowest energy).
    pub applied: bool,
}

fn normalised_local(b: &Obb, p: &Vec3) -> Vec3 {
    b.to_local(p)
        .component_div(&b.half_lengths().map(|h| h.max(1e-12)))
}

fn from_normalised(b: &Obb, u: &Vec3) -> Vec3 {
    b.to_world(&u.component_mul(&b.half_lengths()))
}

/// The seams of one source: for every pair of its placed boxes within `contact_tolerance` of
/// its diagonal of which at least one belongs to a `chosen` part, the seam seen from each
/// side, with their closest points. The source is placed in the assembly by
/// `x -> scale * rotation * x + shift`.
pub fn source_seams(
    shape: &Shape,
    chosen: &[usize],
    source: usize,
    (rotation, scale, shift): (&Matrix3<f64>, f64, &Vec3),
    contact_tolerance: f64,
) -> Vec<Seam> {
    let place = |b: &Obb| {
        let turned = b.transformed(rotation, &Vec3::zeros());
        Obb {
            center: rotation * b.center * scale + shift,
            lengths: b.lengths * scale,
            axes: turned.axes,
        }
    };
    let place_point = |p: &Vec3| rotation * p * scale + shift;
    let placed = shape.placed_boxes();
    let tol = contact_tolerance * shape.diagonal();
    let is_chosen = |p: usize| chosen.contains(&p);
    let provenance = |p: usize| Provenance {
        shape: shape.id.clone(),
        part: p,
    };
    // Every contact of the source: (box, box, point on the first, point on the second).
    let mut contacts: Vec<(usize, usize, Vec3, Vec3)> = Vec::new();
    for (i, k) in placed.iter().enumerate() {
        for (j, l) in placed.iter().enumerate().skip(i + 1) {
            if k.part == l.part || aabb_gap(&k.obb, &l.obb) > tol || box_distance(&k.obb, &l.obb) > tol {
                continue;
            }
            let c = closest_points(&k.obb, &l.obb);
            contacts.push((i, j, place_point(&c.on_a), place_point(&c.on_b)));
            contacts.push((j, i, place_point(&c.on_b), place_point(&c.on_a)));
        }
    }
    let boxes: Vec<Obb> = placed.iter().map(|b| place(&b.obb)).collect();
    let seam = |a: usize, on_a: &Vec3, toward: &Vec3, b: usize, on_b: &Vec3, from: &Vec3| Seam {
        source,
        part: provenance(placed[a].part),
        instance: placed[a].instance,
        part_box: boxes[a],
        on_part: normalised_local(&boxes[a], on_a),
        on_part_face: FacePoint::facing(&boxes[a], on_a, toward),
        lost_part: provenance(placed[b].part),
        lost_instance: placed[b].instance,
        lost: boxes[b],
        on_lost: FacePoint::facing(&boxes[b], on_b, from),
    };
    let mut seams = Vec::new();
    for &(a, b, on_a, on_b) in &contacts {
        if !is_chosen(placed[a].part) {
            continue;
        }
        seams.push(seam(a, &on_a, &boxes[b].center, b, &on_b, &boxes[a].center));
    }
    seams
}

/// Which scales of a source may differ: symmetry groups must stay groups under the scaling.
#[derive(Debug, Clone, Copy, PartialEq)]
enum ScaleFreedom {
    /// x, y and z independently.
    PerAxis,
    /// The two axes across world axis k together (a rotation about axis k).
    Across(usize),
    Uniform,
}

impl ScaleFreedom {
    /// Basis of the allowed scale changes (3 x m).
    fn basis(self) -> Vec<Vec3> {
        match self {
            ScaleFreedom::PerAxis => vec![Vec3::x(), Vec3::y(), Vec3::z()],
            ScaleFreedom::Across(k) => {
                let mut across = Vec3::repeat(1.0);
                across[k] = 0.0;
                let mut along = Vec3::zeros();
                along[k] = 1.0;
                vec![across, along]
            }
            ScaleFreedom::Uniform => vec![Vec3::repeat(1.0)],
        }
    }
}

fn world_axis(v: &Vec3) -> Option<usize> {
    (0..3).find(|&k| v[k].abs() > 1.0 - 1e-3)
}

/// Whether a source has a mirror group (wholly its own) whose vertical plane is turned away
/// from both world axes x and z by more than 5 degrees.
fn askew(shape: &Shape, part_source: &[Option<usize>], source: usize) -> bool {
    let Some(h) = &shape.hierarchy else {
        return false;
    };
    let limit = 5f64.to_radians().sin();
    h.nodes.iter().enumerate().any(|(id, node)| {
        let Node::Sym {
            symmetry: Symmetry::Reflect { normal, .. },
            ..
        } = node
        else {
            return false;
        };
        normal.y.abs() < 0.3
            && normal.x.abs().min(normal.z.abs()) > limit
            && h.all_parts(id).iter().all(|&p| part_source[p] == Some(source))
    })
}

/// Symmetry groups whose parts all come from `source` decide how it may be scaled.
fn scale_freedom(shape: &Shape, part_source: &[Option<usize>], source: usize) -> ScaleFreedom {
    let Some(h) = &shape.hierarchy else {
        return ScaleFreedom::PerAxis;
    };
    let mut freedom = ScaleFreedom::PerAxis;
    for (id, node) in h.nodes.iter().enumerate() {
        let Node::Sym { symmetry, .. } = node else {
            continue;
        };
        if !h.all_parts(id).iter().any(|&p| part_source[p] == Some(source)) {
            continue;
        }
        let needs = match symmetry {
            Symmetry::Reflect { normal, .. } => {
                world_axis(normal).map_or(ScaleFreedom::Uniform, |_| ScaleFreedom::PerAxis)
            }
            Symmetry::Rotate { axis, .. } => {
                world_axis(axis).map_or(ScaleFreedom::Uniform, ScaleFreedom::Across)
            }
            Symmetry::Translate { .. } => ScaleFreedom::PerAxis,
        };
        freedom = match (freedom, needs) {
            (f, ScaleFreedom::PerAxis) => f,
            (ScaleFreedom::PerAxis, n) => n,
            (a, b) if a == b => a,
            _ => ScaleFreedom::Uniform,
        };
    }
    freedom
}

/// A seam with its current points and counterpart.
#[derive(Debug, Clone, Serialize)]
pub struct SeamMatch {
    /// Index into [`Attachment::seams`].
    pub seam: usize,
    /// Source of the seam's chosen part.
    pub source: usize,
    /// The placed box (index into [`Shape::placed_boxes`]) standing in for the left-out part.
    pub counterpart: usize,
    /// Source of the counterpart.
    pub target_source: usize,
    /// The seam point on the chosen part and where it should be.
    pub p: Vec3,
    /// Where `p` should be: the seam's contact point mapped onto the counterpart (world).
    pub q: Vec3,
    /// How much the seam counts (1 for a counterpart just like the left-out part).
    pub weight: f64,
}

type Linearised = SeamMatch;

/// Box `b` under `x -> c + D (x - c) + t` (D diagonal): the centre exactly, each side length
/// scaled by the stretch of its axis (exact for boxes along the world axes).
fn scale_box(b: &Obb, d: &Vec3, c: &Vec3, t: &Vec3) -> Obb {
    let center = c + d.component_mul(&(b.center - c)) + t;
    let lengths = Vec3::from_fn(|k, _| b.lengths[k] * d.component_mul(&b.axes[k]).norm());
    Obb {
        center,
        lengths,
        ..*b
    }
}

/// The source of every part of `shape` (by provenance; `None` for synthesised parts).
pub fn part_sources(shape: &Shape, attachment: &Attachment) -> Vec<Option<usize>> {
    shape
        .parts
        .iter()
        .map(|p| {
            p.provenance
                .as_ref()
                .and_then(|v| attachment.source_of.get(v).copied())
        })
        .collect()
}

/// Whether part `q` of `shape` stands in for a neighbour that part `p` had in its own source
/// (or the other way round): `q` is the counterpart, at least `like` alike
/// ([`SeamMatch::weight`]), of one of the open seams of `p`.
pub fn replaces_neighbour(shape: &Shape, attachment: &Attachment, p: usize, q: usize, like: f64) -> bool {
    let placed = shape.placed_boxes();
    let prov = |i: usize| shape.parts[i].provenance.as_ref();
    seam_matches(shape, attachment).iter().any(|m| {
        let seam = &attachment.seams[m.seam];
        let c = placed[m.counterpart].part;
        m.weight >= like
            && ((Some(&seam.part) == prov(p) && c == q) || (Some(&seam.part) == prov(q) && c == p))
    })
}

/// Every seam whose part is still there, with its counterpart in the shape as it stands.
pub fn seam_matches(shape: &Shape, attachment: &Attachment) -> Vec<SeamMatch> {
    let part_source = part_sources(shape, attachment);
    linearise(shape, attachment, &part_source, shape.diagonal().max(1e-12))
}

fn linearise(
    shape: &Shape,
    attachment: &Attachment,
    part_source: &[Option<usize>],
    diag: f64,
) -> Vec<Linearised> {
    let opts = &attachment.options;
    let placed = shape.placed_boxes();
    let placed_source: Vec<Option<usize>> = placed.iter().map(|b| part_source[b.part]).collect();
    let index: HashMap<(&Provenance, u32), usize> = placed
        .iter()
        .enumerate()
        .filter_map(|(i, b)| {
            shape.parts[b.part]
                .provenance
                .as_ref()
                .map(|p| ((p, b.instance), i))
        })
        .collect();
    let mut out = Vec::new();
    for (si, seam) in attachment.seams.iter().enumerate() {
        // Open only while the part is there and its neighbour is not.
        let Some(&k) = index.get(&(&seam.part, seam.instance)) else {
            continue;
        };
        if index.contains_key(&(&seam.lost_part, seam.lost_instance)) {
            continue;
        }
        let kb = placed[k].obb.relabeled_like(&seam.part_box);
        let (deep_p, surface_p) = (
            from_normalised(&kb, &seam.on_part),
            seam.on_part_face.on_surface(&kb),
        );
        // The left-out box follows its chosen neighbour rigidly.
        let r = kb.rotation() * seam.part_box.rotation().transpose();
        let lost = Obb {
            center: kb.center + r * (seam.lost.center - seam.part_box.center),
            lengths: seam.lost.lengths,
            axes: seam.lost.axes.map(|a| r * a),
        };
        // The counterpart most like the left-out part, ties (the two halves of a split seat)
        // going to the one whose target is nearest the seam point. Parts that were sunk into
        // each other stay as deep as they were on a counterpart just like the left-out part,
        // and meet face to face on an unlike one ([`AttachOptions::surface_contact`]).
        let best = (0..placed.len())
            .filter(|&j| placed_source[j].is_some_and(|s| s != seam.source))
            .map(|j| {
                let u = unlikeness(&lost, &placed[j].obb, diag, opts);
                let like = (-u).exp();
                let c = placed[j].obb.relabeled_like(&lost);
                let (p, q) = if opts.surface_contact {
                    // Only a near-identical counterpart keeps the depth.
                    let keep = like.powi(DEPTH_SHARPNESS);
                    let q = seam.on_lost.on_surface(&c).lerp(&seam.on_lost.on(&c), keep);
                    (surface_p.lerp(&deep_p, keep), q)
                } else {
                    (deep_p, seam.on_lost.on(&c))
                };
                let reach = (p - q).norm() / (opts.position_width * diag).max(1e-12);
                (u + reach * reach, like, p, q, j)
            })
            .min_by(|a, b| a.0.total_cmp(&b.0));
        let Some((_, like, p, q, j)) = best else { continue };
        out.push(Linearised {
            seam: si,
            counterpart: j,
            source: seam.source,
            target_source: placed_source[j].expect("filtered"),
            p,
            q,
            weight: like,
        });
    }
    // A left-out part touched by several boxes (a seat slab on four legs) counts once per
    // box pair it had, split among them, so many small contacts do not outvote one big one.
    let mut shared: HashMap<(usize, [i64; 3]), usize> = HashMap::new();
    let key = |l: &Linearised| {
        let c = attachment.seams[l.seam].lost.center * 1e6;
        (l.source, [c.x as i64, c.y as i64, c.z as i64])
    };
    for l in &out {
        *shared.entry(key(l)).or_default() += 1;
    }
    for l in &mut out {
        l.weight /= shared[&key(l)] as f64;
    }
    out
}

/// How the depth kept falls with unlikeness: `likeness ^ DEPTH_SHARPNESS` of it.
pub const DEPTH_SHARPNESS: i32 = 4;

/// How unlike a left-out box a candidate counterpart is: squared shape and position distances
/// over their widths (0 for the same box; 1 when one of them is at its width).
fn unlikeness(lost: &Obb, candidate: &Obb, diag: f64, opts: &AttachOptions) -> f64 {
    let centred = candidate.translated(&(lost.center - candidate.center));
    let shape = lost.corner_distance(&centred) / (opts.shape_width * diag).max(1e-12);
    let position = (lost.center - candidate.center).norm() / (opts.position_width * diag).max(1e-12);
    shape * shape + position * position
}

fn source_boxes(shape: &Shape, part_source: &[Option<usize>], source: usize) -> Vec<Obb> {
    shape
        .placed_boxes()
        .iter()
        .filter(|b| part_source[b.part] == Some(source))
        .map(|b| b.obb)
        .collect()
}

/// Whether `boxes` are mirror images of each other across the plane through `centre` normal to
/// world axis `k`: every mirrored box lands within [`MIRROR_TOLERANCE`] of the diagonal
/// (corner distance) of a box, on average.
fn mirrored(boxes: &[Obb], k: usize, centre: &Vec3, diag: f64) -> bool {
    if boxes.is_empty() {
        return false;
    }
    let mut h = Matrix3::identity();
    h[(k, k)] = -1.0;
    let offset = centre - h * centre;
    let error: f64 = boxes
        .iter()
        .map(|b| {
            let m = b.transformed(&h, &offset);
            boxes
                .iter()
                .map(|o| m.corner_distance(o))
                .fold(f64::INFINITY, f64::min)
        })
        .sum::<f64>()
        / boxes.len() as f64;
    error <= MIRROR_TOLERANCE * diag
}

/// Mean corner distance (relative to the diagonal) within which a source's boxes count as
/// mirror images of each other across a world-axis plane through its centre; mirror planes
/// that two sources share are lined up by the solve.
pub const MIRROR_TOLERANCE: f64 = 0.03;

/// A point on the axis of a rotation group about the up axis whose parts all come from
/// `source` (the largest such group), placed where its copies are.
fn vertical_axis_point(shape: &Shape, part_source: &[Option<usize>], source: usize) -> Option<Vec3> {
    let h = shape.hierarchy.as_ref()?;
    h.nodes
        .iter()
        .enumerate()
        .filter_map(|(id, node)| {
            let Node::Sym {
                symmetry: Symmetry::Rotate { axis, point, .. },
                ..
            } = node
            else {
                return None;
            };
            let parts = h.all_parts(id);
            (axis.y.abs() > 1.0 - 1e-3
                && !parts.is_empty()
                && parts.iter().all(|&p| part_source[p] == Some(source)))
            .then_some((parts.len(), *point))
        })
        .max_by_key(|&(n, _)| n)
        .map(|(_, point)| point)
}

fn centre_of(shape: &Shape, part_source: &[Option<usize>], source: usize) -> Option<Vec3> {
    let boxes: Vec<Obb> = shape
        .placed_boxes()
        .iter()
        .filter(|b| part_source[b.part] == Some(source))
        .map(|b| b.obb)
        .collect();
    crate::geom::obb::bounds_of(&boxes).map(|(lo, hi)| (lo + hi) * 0.5)
}

/// Moves every source but the first as a group so the seams close (see the module docs).
/// Symmetry groups within a source move with it. Returns what was done; a shape without seams
/// that find counterparts is left as it is.
pub fn attach(shape: &mut Shape, attachment: &Attachment) -> AttachReport {
    let opts = attachment.options;
    let part_source = part_sources(shape, attachment);
    let diag = shape.diagonal().max(1e-12);
    let mut report = AttachReport {
        seams: attachment.seams.len(),
        ..Default::default()
    };
    let sources: Vec<usize> = {
        let mut s: Vec<usize> = part_source.iter().flatten().copied().collect();
        s.sort_unstable();
        s.dedup();
        s
    };
    let Some(&anchor) = sources.first() else {
        return report;
    };
    let free: Vec<usize> = sources.iter().copied().filter(|&s| s != anchor).collect();
    let bases: Vec<Vec<Vec3>> = free
        .iter()
        .map(|&s| scale_freedom(shape, &part_source, s).basis())
        .collect();
    // Column offset of each free source's unknowns: 3 translations, its scale basis, then a
    // turn about the up axis.
    let mut offset = Vec::with_capacity(free.len());
    let mut n = 0;
    for b in &bases {
        offset.push(n);
        n += 4 + b.len();
    }
    let yaw_col = |f: usize| offset[f] + 3 + bases[f].len();
    let turns: Vec<bool> = free.iter().map(|&s| askew(shape, &part_source, s)).collect();
    let slot = |s: usize| free.iter().position(|&f| f == s);
    let mut cumulative: HashMap<usize, (Vec3, Vec3, f64)> = free
        .iter()
        .map(|&s| (s, (Vec3::zeros(), Vec3::repeat(1.0), 0.0)))
        .collect();
    // Per seam: how well it closed in the previous round.
    let mut robust: HashMap<usize, f64> = HashMap::new();
    for round in 0..opts.rounds.max(1) {
        let lin = linearise(shape, attachment, &part_source, diag);
        let residual = |l: &Linearised| (l.p - l.q).norm() / diag;
        if round == 0 {
            report.matched = lin.len();
            report.residual_before = mean(lin.iter().map(residual));
        }
        if lin.is_empty() || n == 0 {
            break;
        }
        let weights: Vec<f64> = lin
            .iter()
            .map(|l| l.weight * robust.get(&l.seam).copied().unwrap_or(1.0))
            .collect();
        let centres: Vec<Vec3> = free
            .iter()
            .map(|&s| centre_of(shape, &part_source, s).unwrap_or_default())
            .collect();
        // Mirror planes (x or z) that the anchor and a free source both have: their centres
        // line up along that axis (bilateral symmetry survives the merge).
        let anchor_boxes = source_boxes(shape, &part_source, anchor);
        let anchor_centre = centre_of(shape, &part_source, anchor).unwrap_or_default();
        // A source turned about a vertical axis (a swivel base) is symmetric about every
        // vertical plane through that axis, however its copies happen to fall.
        let anchor_axis = vertical_axis_point(shape, &part_source, anchor);
        let mut planes: Vec<(usize, usize, f64)> = Vec::new();
        for (f, &s) in free.iter().enumerate() {
            let boxes = source_boxes(shape, &part_source, s);
            let axis = vertical_axis_point(shape, &part_source, s);
            for k in [0, 2] {
                let anchor_at = anchor_axis
                    .map(|a| a[k])
                    .or_else(|| mirrored(&anchor_boxes, k, &anchor_centre, diag).then_some(anchor_centre[k]));
                let free_at = axis
                    .map(|a| a[k])
                    .or_else(|| mirrored(&boxes, k, &centres[f], diag).then_some(centres[f][k]));
                if let (Some(want), Some(at)) = (anchor_at, free_at) {
                    planes.push((f, k, want - at));
                }
            }
        }
        // Rows: 3 per seam (scaled by diag so the unknowns are relative), the planes, then
        // regularisers (one per unknown).
        let rows = 3 * lin.len() + planes.len() + n;
        let mut a = DMatrix::<f64>::zeros(rows, n);
        let mut b = DVector::<f64>::zeros(rows);
        for (i, l) in lin.iter().enumerate() {
            let w = weights[i].sqrt();
            for k in 0..3 {
                let row = 3 * i + k;
                b[row] = -w * (l.p[k] - l.q[k]) / diag;
                for (point, s, sign) in [(l.p, l.source, 1.0), (l.q, l.target_source, -1.0)] {
                    let Some(f) = slot(s) else { continue };
                    let o = offset[f];
                    // Translation in units of the diagonal.
                    a[(row, o + k)] += sign * w;
                    for (m, basis) in bases[f].iter().enumerate() {
                        a[(row, o + 3 + m)] += sign * w * basis[k] * (point[k] - centres[f][k]) / diag;
                    }
                    // d/dyaw of R(yaw) (x - c) at yaw 0: y x (x - c).
                    let turn = Vec3::y().cross(&(point - centres[f]));
                    a[(row, yaw_col(f))] += sign * w * turn[k] / diag;
                }
            }
        }
        let mut row = 3 * lin.len();
        for &(f, k, shift) in &planes {
            a[(row, offset[f] + k)] = opts.plane_weight.sqrt();
            b[row] = opts.plane_weight.sqrt() * shift / diag;
            row += 1;
        }
        for (f, basis) in bases.iter().enumerate() {
            for k in 0..3 {
                a[(row, offset[f] + k)] = opts.translation_weight.sqrt();
                row += 1;
            }
            for dir in basis {
                // A basis direction along y alone is the vertical scale.
                let w = if dir.x == 0.0 && dir.z == 0.0 {
                    opts.vertical_scale_weight
                } else {
                    opts.scale_weight
                };
                a[(
                    row,
                    offset[f] + 3 + basis.iter().position(|b| b == dir).expect("in basis"),
                )] = w.sqrt();
                row += 1;
            }
            // Only a source whose own mirror planes stand askew of the world axes may turn
            // (datasets put shapes along the axes; PSB meshes face anywhere).
            let held = planes.iter().any(|p| p.0 == f) || !turns[f];
            a[(row, yaw_col(f))] = if held { 1e3 } else { opts.yaw_weight.sqrt() };
            row += 1;
        }
        let ata = a.transpose() * &a;
        let atb = a.transpose() * &b;
        let Some(x) = ata.cholesky().map(|c| c.solve(&atb)) else {
            break;
        };
        let mut moves: Vec<Motion> = Vec::new();
        for (f, &s) in free.iter().enumerate() {
            let o = offset[f];
            let t = Vec3::new(x[o], x[o + 1], x[o + 2]) * diag;
            let mut e = Vec3::zeros();
            for (m, basis) in bases[f].iter().enumerate() {
                e += basis * x[o + 3 + m];
            }
            let (cum_t, cum_d, cum_yaw) = cumulative[&s];
            // Keep the total scale and turn within their limits.
            let total = cum_d.component_mul(&(Vec3::repeat(1.0) + e));
            let clamped = total.map(|v| v.clamp(1.0 - opts.scale_limit, 1.0 + opts.scale_limit));
            let d = clamped.component_div(&cum_d);
            let yaw = (cum_yaw + x[yaw_col(f)]).clamp(-opts.yaw_limit, opts.yaw_limit) - cum_yaw;
            cumulative.insert(s, (cum_t + t, clamped, cum_yaw + yaw));
            moves.push(Motion {
                source: s,
                scale: d,
                yaw,
                centre: centres[f],
                translation: t,
            });
        }
        apply_motions(shape, &part_source, &moves);
        // Weights for the next round from how well each seam closed.
        robust = linearise(shape, attachment, &part_source, diag)
            .iter()
            .map(|l| {
                let r = (l.p - l.q).norm() / (opts.robust_width * diag);
                (l.seam, 1.0 / (1.0 + r * r))
            })
            .collect();
    }
    let fin = linearise(shape, attachment, &part_source, diag);
    report.residual_after = mean(fin.iter().map(|l| (l.p - l.q).norm() / diag));
    report.motions = free
        .iter()
        .map(|s| {
            let (t, d, yaw) = cumulative[s];
            SourceMotion {
                source: *s,
                translation: (t / diag).into(),
                scale: d.into(),
                yaw_degrees: yaw.to_degrees(),
            }
        })
        .collect();
    report
}

/// Gaps under a foot smaller than this share of the diagonal count as standing on the floor.
pub const GROUND_TOLERANCE: f64 = 0.005;

/// Whether a shape stands: its centre of mass over the support polygon of the box corners
/// within `ground_tolerance` of the diagonal of its lowest point.
fn stands(shape: &Shape, ground_tolerance: f64) -> (bool, f64) {
    let boxes: Vec<Obb> = shape.placed_boxes().iter().map(|b| b.obb).collect();
    let s = crate::geom::support::support_with(&boxes, ground_tolerance);
    (s.stands, s.margin)
}

/// When a shape does not stand (its centre of mass is not over the support polygon of the box
/// corners within `ground_tolerance` of the diagonal of its lowest point), stretches every
/// leg-like part (a box whose longest axis points within 45 degrees of up and is at least 1.5
/// times its other sides) whose foot stops short of the floor, by at most `reach` of the diagonal,
/// down to it, its upper end kept in place; kept when the shape then stands better. Legs of
/// one chair under the seat of another at a different height, or unequal legs in the data,
/// otherwise leave the shape on two legs. A shape that stands is left alone. Symmetry copies
/// follow their generator. Returns the number of parts stretched.
pub fn ground(shape: &mut Shape, reach: f64, ground_tolerance: f64) -> usize {
    if reach <= 0.0 {
        return 0;
    }
    let (standing, margin) = stands(shape, ground_tolerance);
    if standing {
        return 0;
    }
    let placed = shape.placed_boxes();
    let Some(floor) = placed.iter().map(|b| b.obb.aabb().0.y).min_by(f64::total_cmp) else {
        return 0;
    };
    let diag = shape.diagonal().max(1e-12);
    // Each part's lowest placed copy (copies of a mirrored pair stand at the same height).
    let mut lowest = vec![f64::INFINITY; shape.parts.len()];
    for b in &placed {
        lowest[b.part] = lowest[b.part].min(b.obb.aabb().0.y);
    }
    let mut grounded = shape.clone();
    let mut stretched = 0;
    for (i, part) in grounded.parts.iter_mut().enumerate() {
        let gap = lowest[i] - floor;
        if !(gap > GROUND_TOLERANCE * diag && gap <= reach * diag) {
            continue;
        }
        let b = part.obb;
        let long = (0..3)
            .max_by(|&x, &y| b.lengths[x].total_cmp(&b.lengths[y]))
            .expect("three axes");
        let up = b.axes[long].y;
        let others = (0..3)
            .filter(|&k| k != long)
            .map(|k| b.lengths[k])
            .fold(0.0, f64::max);
        if up.abs() < std::f64::consts::FRAC_1_SQRT_2 || b.lengths[long] < 1.5 * others {
            continue;
        }
        // The lower end of the long axis moves down by `gap`; the upper end stays.
        let down = b.axes[long] * -up.signum();
        let extra = gap / up.abs();
        part.obb.lengths[long] += extra;
        part.obb.center += down * (extra * 0.5);
        stretched += 1;
    }
    if stretched > 0 && stands(&grounded, ground_tolerance).1 > margin {
        *shape = grounded;
        stretched
    } else {
        0
    }
}

/// What follows attaching the sources: floating groups moved to touch ([`reattach`]), then
/// legs grounded ([`ground`]).
pub fn settle(shape: &mut Shape, opts: &AttachOptions) {
    // A group that moved may bring the next within reach.
    for _ in 0..REATTACH_ROUNDS {
        if reattach(shape, opts.reattach_gap) == 0 {
            break;
        }
    }
    ground(shape, opts.ground_reach, opts.ground_tolerance);
}

/// Most [`reattach`] passes in [`settle`].
pub const REATTACH_ROUNDS: usize = 3;

/// Boxes this close (relative to the diagonal) touch, for [`reattach`] (as composition's
/// floating count has it).
pub const REATTACH_CONTACT: f64 = 0.02;

/// Moves every group of boxes that floats (a component of the contact graph other than the
/// largest) by at most `max_gap` of the diagonal from the largest, until it touches it: wheels
/// hanging under a base, a rail of one chair beside the legs of another. A part moves as its
/// own box does; a symmetry copy's move is its generator's mapped by the group, so a group
/// moves only when all its floating copies ask for the same generator move, and not at all
/// when one of its copies already touches the rest. A group holding several copies of a part
/// (a star base, a mirrored pair of legs joined by a rail) moves by a move its symmetries keep,
/// slid along until it touches: the nearest move's symmetric part when that keeps half of it,
/// else the one direction the group's symmetries keep (a rotation axis), towards the rest;
/// never across a mirror plane. Kept only when fewer boxes float after. Returns the number of
/// parts moved.
pub fn reattach(shape: &mut Shape, max_gap: f64) -> usize {
    if max_gap <= 0.0 {
        return 0;
    }
    let floating = |s: &Shape| -> (
        usize,
        Vec<Vec<usize>>,
        usize,
        Vec<crate::structure::shape::Instance>,
        f64,
    ) {
        let inst = s.instances();
        let boxes: Vec<Obb> = inst.iter().map(|i| i.obb).collect();
        let tol = REATTACH_CONTACT * crate::geom::contact::shape_diagonal(&boxes);
        let comps = crate::geom::contact::contact_components(&boxes, tol);
        let volume = |c: &[usize]| c.iter().map(|&i| boxes[i].volume()).sum::<f64>();
        let main = (0..comps.len())
            .max_by(|&a, &b| {
                comps[a]
                    .len()
                    .cmp(&comps[b].len())
                    .then(volume(&comps[a]).total_cmp(&volume(&comps[b])))
            })
            .unwrap_or(0);
        let n = boxes.len() - comps.get(main).map_or(0, Vec::len);
        (n, comps, main, inst, tol)
    };
    let (before, comps, main, inst, contact) = floating(shape);
    if before == 0 {
        return 0;
    }
    let diag = shape.diagonal().max(1e-12);
    let in_main: std::collections::HashSet<usize> = comps[main].iter().map(|&i| inst[i].part).collect();
    // The moves each part's own box is asked for, one per floating copy.
    let mut asks: HashMap<usize, Vec<Vec3>> = HashMap::new();
    for (ci, c) in comps.iter().enumerate() {
        if ci == main {
            continue;
        }
        let mut best: Option<(f64, Vec3)> = None;
        for &i in c {
            for &j in &comps[main] {
                if aabb_gap(&inst[i].obb, &inst[j].obb) > best.map_or(max_gap * diag, |b| b.0) {
                    continue;
                }
                let cp = closest_points(&inst[i].obb, &inst[j].obb);
                if cp.distance <= max_gap * diag && best.is_none_or(|b| cp.distance < b.0) {
                    best = Some((cp.distance, cp.on_b - cp.on_a));
                }
            }
        }
        let Some((_, t)) = best else { continue };
        // The group moves rigidly, so each part's copies in it must ask the same of the part.
        // When they do not, a move every copy maps to itself (see [`symmetric_direction`]),
        // slid along until the group touches: a star base rises along its column's axis.
        let Some(mut group) = generator_moves(&inst, c, &t) else {
            continue;
        };
        if !group.values().all(|a| asks_agree(a, diag)) {
            let slid = symmetric_projector(&inst, c)
                .and_then(|p| symmetric_direction(&inst, c, &comps[main], &p, &t))
                .and_then(|d| slide_to_contact(&inst, c, &comps[main], &d, max_gap * diag, contact))
                .and_then(|slid| generator_moves(&inst, c, &slid));
            match slid {
                Some(moves) => group = moves,
                None => continue,
            }
        }
        for (part, moves) in group {
            asks.entry(part).or_default().extend(moves);
        }
    }
    // Copies of a group ask for about the same move when the group floats as a whole (its
    // axis or plane a little off the part it hangs from): their mean; otherwise none.
    let agreed: HashMap<usize, Vec3> = asks
        .iter()
        .filter(|(part, _)| !in_main.contains(part))
        .filter(|(_, ask)| asks_agree(ask, diag))
        .map(|(&part, ask)| (part, ask.iter().sum::<Vec3>() / ask.len() as f64))
        .collect();
    // A group moves whole or not at all: moving some of its parts would break it apart.
    let mut movable: std::collections::HashSet<usize> = std::collections::HashSet::new();
    for (ci, c) in comps.iter().enumerate() {
        if ci != main && c.iter().all(|&i| agreed.contains_key(&inst[i].part)) {
            movable.extend(c.iter().map(|&i| inst[i].part));
        }
    }
    // ... and a part in several groups (copies of one generator) only when all of them move.
    movable.retain(|&part| {
        comps
            .iter()
            .enumerate()
            .filter(|(ci, c)| *ci != main && c.iter().any(|&i| inst[i].part == part))
            .all(|(_, c)| c.iter().all(|&i| agreed.contains_key(&inst[i].part)))
    });
    let mut trial = shape.clone();
    let mut moved = 0;
    for part in movable {
        trial.parts[part].obb.center += agreed[&part];
        moved += 1;
    }
    if moved > 0 && floating(&trial).0 < before {
        *shape = trial;
        moved
    } else {
        0
    }
}

/// Whether the generator moves asked by a part's copies are about one move: each within a
/// quarter of their mean (and a thousandth of the diagonal).
fn asks_agree(asks: &[Vec3], diag: f64) -> bool {
    let mean = asks.iter().sum::<Vec3>() / asks.len().max(1) as f64;
    asks.iter()
        .all(|a| (a - mean).norm() <= 0.25 * mean.norm() + 1e-3 * diag)
}

/// The moves of each part's own box that moving every box of `group` by `t` asks for, one per
/// copy in the group; None when a copy's map is not invertible.
fn generator_moves(
    inst: &[crate::structure::shape::Instance],
    group: &[usize],
    t: &Vec3,
) -> Option<HashMap<usize, Vec<Vec3>>> {
    let mut moves: HashMap<usize, Vec<Vec3>> = HashMap::new();
    for &i in group {
        moves
            .entry(inst[i].part)
            .or_default()
            .push(inst[i].linear.try_inverse()? * t);
    }
    Some(moves)
}

/// The least share of the nearest move that the symmetric move must keep, in [`reattach`].
const SYMMETRIC_SHARE: f64 = 0.5;

/// The projection onto the moves that every symmetry copy in the group `group` (indices into
/// `inst`) maps to itself, so that moving each part's own box by such a move moves every copy
/// by it too: the identity averaged over each part's copies (their maps relative to one of
/// them), repeated until it holds. None when the group holds a copy whose map is not
/// invertible.
fn symmetric_projector(inst: &[crate::structure::shape::Instance], group: &[usize]) -> Option<Matrix3<f64>> {
    // In part order, so the averaging (and the composition after it) is the same every run.
    let mut by_part: std::collections::BTreeMap<usize, Vec<Matrix3<f64>>> = Default::default();
    for &i in group {
        by_part.entry(inst[i].part).or_default().push(inst[i].linear);
    }
    let mut relative: Vec<Vec<Matrix3<f64>>> = Vec::new();
    for maps in by_part.values().filter(|m| m.len() > 1) {
        let first_inverse = maps[0].try_inverse()?;
        relative.push(maps.iter().map(|m| m * first_inverse).collect());
    }
    let mut projector = Matrix3::identity();
    for _ in 0..SYMMETRIC_MOVE_ROUNDS {
        let before = projector;
        for maps in &relative {
            projector = maps.iter().map(|m| m * projector).sum::<Matrix3<f64>>() / maps.len() as f64;
        }
        if (projector - before).norm() <= 1e-9 {
            break;
        }
    }
    Some(projector)
}

/// Most averaging rounds in [`symmetric_projector`] (one suffices for whole symmetry groups).
const SYMMETRIC_MOVE_ROUNDS: usize = 32;

/// The direction a floating group `group` may move in towards `main`, given the nearest move
/// `t` and the projection onto its symmetric moves: the symmetric part of `t` when it keeps
/// most of it; when only one direction is symmetric (a rotation axis), that direction, the way
/// towards `main`; else none (a mirrored group asked to move across its plane has a width
/// mismatch, which no translation mends).
fn symmetric_direction(
    inst: &[crate::structure::shape::Instance],
    group: &[usize],
    main: &[usize],
    projector: &Matrix3<f64>,
    t: &Vec3,
) -> Option<Vec3> {
    let sym = projector * t;
    if sym.norm() >= SYMMETRIC_SHARE * t.norm() {
        return Some(sym);
    }
    if projector.trace().round() as i64 != 1 {
        return None;
    }
    let axis = (0..3)
        .map(|k| projector.column(k).into_owned())
        .max_by(|a, b| a.norm().total_cmp(&b.norm()))?
        .normalize();
    let centre =
        |ids: &[usize]| ids.iter().map(|&i| inst[i].obb.center).sum::<Vec3>() / ids.len().max(1) as f64;
    let along = if sym.dot(&axis).abs() > 1e-9 * (1.0 + t.norm()) {
        sym.dot(&axis)
    } else {
        (centre(main) - centre(group)).dot(&axis)
    };
    (along != 0.0).then(|| axis * along.signum())
}

/// The shortest move along `direction` (at most `reach` long) after which the group `group`
/// touches the group `main` (boxes within a quarter of the `contact` tolerance, searched in
/// steps of that size), or else the first after which it stops closing in while well within
/// `contact`; None when it passes farther off.
fn slide_to_contact(
    inst: &[crate::structure::shape::Instance],
    group: &[usize],
    main: &[usize],
    direction: &Vec3,
    reach: f64,
    contact: f64,
) -> Option<Vec3> {
    let length = direction.norm();
    if length <= 1e-12 || reach <= 0.0 || contact <= 0.0 {
        return None;
    }
    let unit = direction / length;
    let step = 0.25 * contact;
    let steps = (reach / step).ceil().min(SLIDE_STEPS as f64) as usize;
    // The nearest the group comes to `main` moved by `shift` (within `contact`).
    let gap = |shift: &Vec3| {
        let mut nearest = f64::INFINITY;
        for &i in group {
            let mut moved = inst[i].obb;
            moved.center += shift;
            for &j in main {
                if aabb_gap(&moved, &inst[j].obb) <= contact.min(nearest) {
                    nearest = nearest.min(box_distance(&moved, &inst[j].obb));
                }
            }
        }
        nearest
    };
    // The first shift that touches, or where the group stops closing in while already well
    // within the contact tolerance (a leg sliding up beside the other's seat edge, a hair off
    // it: where it reaches the seat's underside, not beyond).
    let mut last: Option<(f64, Vec3)> = None;
    for k in 1..=steps {
        let shift = unit * (k as f64 * step).min(reach);
        let g = gap(&shift);
        if g <= step {
            return Some(shift);
        }
        if let Some((previous, at)) = last {
            if previous < 0.9 * contact && g >= previous - 0.05 * step {
                return Some(at);
            }
        }
        last = Some((g, shift));
    }
    None
}

/// Most steps [`slide_to_contact`] takes (the reach over the step is 50 with the defaults).
const SLIDE_STEPS: usize = 400;

/// Where the line `centre + t * dir` runs inside `b`: the interval of `t`, if any.
fn line_inside(b: &Obb, centre: &Vec3, dir: &Vec3) -> Option<(f64, f64)> {
    let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
    let d = centre - b.center;
    for k in 0..3 {
        let (o, v, h) = (b.axes[k].dot(&d), b.axes[k].dot(dir), 0.5 * b.lengths[k]);
        if v.abs() < 1e-12 {
            if o.abs() > h {
                return None;
            }
            continue;
        }
        let (t0, t1) = ((-h - o) / v, (h - o) / v);
        lo = lo.max(t0.min(t1));
        hi = hi.min(t0.max(t1));
    }
    (lo < hi).then_some((lo, hi))
}

/// `p` cut back along one of its axes to where it enters `q`, when exactly one end of that
/// axis lies inside `q` and the cut keeps at least [`FLUSH_KEEP`] of its length (the shortest
/// such cut): a leg sunk into the other chair's seat ends at the seat's face.
fn flush_against(p: &Obb, q: &Obb) -> Option<Obb> {
    let mut best: Option<(f64, Obb)> = None;
    for k in 0..3 {
        let h = 0.5 * p.lengths[k];
        let Some((t_in, t_out)) = line_inside(q, &p.center, &p.axes[k]) else {
            continue;
        };
        // The kept interval of the axis, [lo, hi] of [-h, h].
        let (lo, hi) = if t_out >= h && t_in > -h && t_in < h {
            (-h, t_in)
        } else if t_in <= -h && t_out < h && t_out > -h {
            (t_out, h)
        } else {
            continue;
        };
        let keep = (hi - lo) / (2.0 * h);
        if keep < FLUSH_KEEP || best.as_ref().is_some_and(|b| b.0 >= keep) {
            continue;
        }
        let mut cut = *p;
        cut.lengths[k] = hi - lo;
        cut.center += p.axes[k] * (0.5 * (lo + hi));
        best = Some((keep, cut));
    }
    best.map(|b| b.1)
}

/// The id of the shape a source was taken from: a shape given twice is renamed `id#n` for its
/// n-th use (`scores compose`, `bench cross --in-place`), and its uses are one shape.
pub fn repeated_source_id(id: &str) -> &str {
    match id.rsplit_once('#') {
        Some((base, n)) if !base.is_empty() && !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()) => base,
        _ => id,
    }
}

/// The least share of a part's length [`flush_seams`] keeps.
pub const FLUSH_KEEP: f64 = 0.6;

/// Where a part of one source shape is sunk into a part of another (a leg into the other
/// chair's seat, a seat slab into the other's cushion), the smaller is cut back along the axis
/// whose one end lies inside the other, to meet it face to face (the larger only where the
/// smaller cannot be cut, keeping [`FLUSH_KEEP`] of its length): the sources meet at their
/// surfaces, as the seams' contacts do (parts of one shape keep the contacts the shape had,
/// sunk or not). Explicit symmetry copies follow their generator; kept only when no more boxes
/// float and the shape stands if it stood. Returns the number of parts cut.
pub fn flush_seams(shape: &mut Shape, ground_tolerance: f64) -> usize {
    let origin = |i: usize| {
        shape.parts[i]
            .provenance
            .as_ref()
            .map(|p| repeated_source_id(&p.shape))
    };
    let Some(h) = shape.hierarchy.as_ref() else {
        return 0;
    };
    let copies: std::collections::HashSet<usize> = (0..h.nodes.len())
        .flat_map(|id| h.sym_instances(id).into_iter().map(|(_, _, c)| c))
        .collect();
    let placed = shape.placed_boxes();
    let mut trial = shape.clone();
    let mut cut = 0;
    for p in 0..shape.parts.len() {
        let (Some(from), false) = (origin(p), copies.contains(&p)) else {
            continue;
        };
        // Against every part of another shape it is sunk into, deepest first (the larger
        // part of the two is cut only where the smaller cannot be).
        let mut own = shape.parts[p].obb;
        let mut hosts: Vec<(f64, Obb)> = placed
            .iter()
            // (Boxes whose bounds meet: a cheap broad phase before the exact overlap.)
            .filter(|b| origin(b.part).is_some_and(|o| o != from) && aabb_gap(&own, &b.obb) <= 0.0)
            .map(|b| (crate::geom::contact::overlap_volume(&own, &b.obb), b.obb))
            .filter(|(v, _)| *v > 1e-3 * own.volume())
            .collect();
        hosts.sort_by(|a, b| b.0.total_cmp(&a.0));
        let mut changed = false;
        for (_, q) in hosts {
            let smaller = own.volume() <= q.volume();
            let host_cuttable = flush_against(&q, &own).is_some();
            if !smaller && host_cuttable {
                continue;
            }
            if let Some(flush) = flush_against(&own, &q) {
                own = flush;
                changed = true;
            }
        }
        if changed {
            trial.parts[p].obb = own;
            cut += 1;
        }
    }
    if cut == 0 {
        return 0;
    }
    trial.sync_explicit_copies();
    let floats = super::optimize::floating_boxes;
    if floats(&trial) > floats(shape)
        || (stands(shape, ground_tolerance).0 && !stands(&trial, ground_tolerance).0)
    {
        return 0;
    }
    *shape = trial;
    cut
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 {
        0.0
    } else {
        s / n as f64
    }
}

/// One round's motion of a source: `x -> c + D R (x - c) + t` with `R` a turn by `yaw` about
/// the up axis through `c` and `D` the per-axis scale.
struct Motion {
    source: usize,
    scale: Vec3,
    yaw: f64,
    centre: Vec3,
    translation: Vec3,
}

/// Applies each motion to every part of its source and to the symmetry groups wholly inside it.
fn apply_motions(shape: &mut Shape, part_source: &[Option<usize>], moves: &[Motion]) {
    for m in moves {
        let turn = nalgebra::Rotation3::from_axis_angle(&Vec3::y_axis(), m.yaw);
        let c = m.centre;
        for (i, part) in shape.parts.iter_mut().enumerate() {
            if part_source[i] == Some(m.source) {
                let turned = part.obb.rotated_about(&turn, &c);
                part.obb = scale_box(&turned, &m.scale, &c, &m.translation);
            }
        }
        if let Some(h) = shape.hierarchy.as_mut() {
            let linear = Matrix3::from_diagonal(&m.scale) * turn.matrix();
            let shift = c - linear * c + m.translation;
            let inside: Vec<bool> = (0..h.nodes.len())
                .map(|id| {
                    matches!(h.nodes[id], Node::Sym { .. })
                        && h.all_parts(id).iter().all(|&p| part_source[p] == Some(m.source))
                })
                .collect();
            for (id, node) in h.nodes.iter_mut().enumerate() {
                if let (true, Node::Sym { symmetry, .. }) = (inside[id], node) {
                    *symmetry = symmetry.transformed(&linear, &shift);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::compose::init::{assemble, Source};
    use crate::compose::optimize::floating_boxes;
    use crate::geom::Symmetry;
    use crate::structure::{Hierarchy, Node, Part};

    /// A seat (part 0) and a back (part 1) on four legs (2..=5) at (+-x, +-z), seat top at
    /// `height`, legs `leg` long: every part a leaf of a chain.
    fn chair(id: &str, x: f64, z: f64, height: f64, leg: f64) -> Shape {
        let b = |c: [f64; 3], l: [f64; 3]| Part::from_obb(Obb::axis_aligned(c.into(), l.into()));
        let seat_y = height - 0.025;
        let mut parts = vec![
            b([0.0, seat_y, 0.0], [2.0 * x + 0.1, 0.05, 2.0 * z + 0.1]),
            b([-x, height + 0.3, 0.0], [0.05, 0.6, 2.0 * z + 0.1]),
        ];
        for (sx, sz) in [(-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)] {
            parts.push(b([sx * x, height - 0.05 - leg / 2.0, sz * z], [0.04, leg, 0.04]));
        }
        Shape::new(id, parts, Some(Hierarchy::chain(6)))
    }

    #[test]
    fn legs_of_another_chair_end_up_under_the_seat_touching_it() {
        // A: a wide seat high up; B: narrow legs set close together, shorter.
        let a = chair("a", 0.3, 0.25, 0.5, 0.45);
        let b = chair("b", 0.22, 0.18, 0.4, 0.35);
        let asm = assemble(&[
            Source {
                parts: Some(vec![0, 1]),
                ..Source::whole(&a)
            },
            Source {
                parts: Some(vec![2, 3, 4, 5]),
                ..Source::whole(&b)
            },
        ])
        .unwrap();
        let mut shape = asm.shape.clone();
        assert!(floating_boxes(&shape) > 0, "the legs start apart from the seat");
        let report = attach(&mut shape, &asm.attachment);
        assert_eq!(report.matched, 8, "{report:?}");
        // (B's legs ask for the seat's corners, A's seat for A's leg positions: a compromise.)
        assert!(report.residual_after < 0.2 * report.residual_before, "{report:?}");
        assert_eq!(floating_boxes(&shape), 0);
        // The seat (source 0, the anchor) did not move; each leg's top meets the seat's bottom
        // under its corner, the legs' spread stretched towards the seat's.
        assert_eq!(shape.parts[0].obb, asm.shape.parts[0].obb);
        let seat = shape.parts[0].obb;
        let seat_bottom = seat.center.y - 0.025;
        for leg in &shape.parts[2..] {
            let top = leg.obb.center.y + leg.obb.lengths.y / 2.0;
            assert!((top - seat_bottom).abs() < 0.01, "{top} vs {seat_bottom}");
            let (dx, dz) = (
                (leg.obb.center.x - seat.center.x).abs(),
                (leg.obb.center.z - seat.center.z).abs(),
            );
            // Spread out from B's (0.22, 0.18) to about A's (0.3, 0.25), within the seat.
            assert!(dx > 0.27 && dx < 0.35 && dz > 0.22 && dz < 0.3, "{dx} {dz}");
        }
        // Legs keep their length (no vertical stretch was needed).
        assert!((shape.parts[2].obb.lengths.y - 0.35).abs() < 0.01);
    }

    #[test]
    fn a_source_with_a_rotation_group_scales_alike_across_its_axis() {
        let mut s = chair("r", 0.2, 0.2, 0.5, 0.4);
        let mut h = Hierarchy::leaf(2);
        let g = h.push(Node::Sym {
            child: 0,
            symmetry: Symmetry::Rotate {
                axis: Vec3::y(),
                point: Vec3::zeros(),
                count: 4,
            },
            copies: vec![],
        });
        let seat = h.push(Node::Leaf { part: 0 });
        let back = h.push(Node::Leaf { part: 1 });
        let top = h.push(Node::Adj {
            left: seat,
            right: back,
        });
        h.root = h.push(Node::Adj { left: top, right: g });
        s.parts.truncate(3);
        s.hierarchy = Some(h);
        let sources = [0usize, 0, 1];
        assert_eq!(scale_freedom(&s, &sources.map(Some), 1), ScaleFreedom::Across(1));
        assert_eq!(scale_freedom(&s, &sources.map(Some), 0), ScaleFreedom::PerAxis);
    }

    #[test]
    fn a_face_point_keeps_its_depth_on_a_thicker_box() {
        let thin = Obb::axis_aligned(Vec3::zeros(), Vec3::new(1.0, 0.04, 1.0));
        let thick = Obb::axis_aligned(Vec3::new(0.0, 0.5, 0.0), Vec3::new(2.0, 0.4, 2.0));
        // 1 cm into the thin plate's bottom, a quarter of the way to its +x side.
        let p = FacePoint::facing(&thin, &Vec3::new(0.125, -0.01, 0.0), &Vec3::new(0.1, -0.5, 0.0));
        assert_eq!((p.axis, p.side), (1, -1.0));
        assert!((p.depth + 0.01).abs() < 1e-12);
        let q = p.on(&thick);
        assert!((q - Vec3::new(0.25, 0.31, 0.0)).norm() < 1e-12, "{q:?}");
    }

    /// A swivel base of five legs (one towards -z, so no mirror across z) under a column, and
    /// its seat, which stood `seat_shift` ahead of the column in z.
    fn swivel(seat_shift: f64) -> Shape {
        let b = |c: [f64; 3], l: [f64; 3]| Part::from_obb(Obb::axis_aligned(c.into(), l.into()));
        let mut parts = vec![
            b([0.0, 0.475, seat_shift], [0.5, 0.05, 0.5]),
            b([0.0, 0.25, 0.0], [0.06, 0.4, 0.06]),
        ];
        let axis_point = Vec3::new(0.0, 0.05, 0.0);
        parts.push(b([0.0, 0.03, -0.15], [0.04, 0.04, 0.3]));
        let mut h = Hierarchy::leaf(2);
        let legs = h.push(Node::Sym {
            child: 0,
            symmetry: Symmetry::Rotate {
                axis: Vec3::y(),
                point: axis_point,
                count: 5,
            },
            copies: vec![],
        });
        let column = h.push(Node::Leaf { part: 1 });
        let base = h.push(Node::Adj {
            left: column,
            right: legs,
        });
        let seat = h.push(Node::Leaf { part: 0 });
        h.root = h.push(Node::Adj {
            left: seat,
            right: base,
        });
        Shape::new("swivel", parts, Some(h))
    }

    #[test]
    fn a_swivel_base_lines_its_axis_up_with_the_other_sources_mirror_plane() {
        // The seat over B's base stood 0.1 ahead of its column, so the seam alone would put
        // the column 0.1 behind the middle of A's seat; A's mirror plane (normal z) holds it in
        // the middle.
        let a = chair("a", 0.3, 0.25, 0.5, 0.45);
        let b = swivel(0.1);
        let asm = assemble(&[
            Source {
                parts: Some(vec![0, 1]),
                ..Source::whole(&a)
            },
            Source {
                parts: Some(vec![1, 2]),
                offset: Vec3::new(0.05, -0.05, 0.07),
                ..Source::whole(&b)
            },
        ])
        .unwrap();
        let mut shape = asm.shape.clone();
        let part_source = part_sources(&shape, &asm.attachment);
        let before = vertical_axis_point(&shape, &part_source, 1).expect("B's legs turn about y");
        let seat_before = shape.parts[0].obb.center;
        assert!(
            (before.z - seat_before.z).abs() > 0.04,
            "{before} under {seat_before}"
        );
        assert!(vertical_axis_point(&shape, &part_source, 0).is_none());
        attach(&mut shape, &asm.attachment);
        let after = vertical_axis_point(&shape, &part_source, 1).unwrap();
        let seat = shape.parts[0].obb.center;
        assert!(
            (after.z - seat.z).abs() < 0.01,
            "axis at z {} under a seat at {}",
            after.z,
            seat.z
        );
        let column = shape.parts.iter().find(|p| {
            p.provenance
                .as_ref()
                .is_some_and(|v| v.shape == "swivel" && v.part == 1)
        });
        let column = column.expect("the column is kept").obb;
        assert!((column.center.z - seat.z).abs() < 0.01, "{}", column.center.z);
        let top = column.center.y + column.lengths.y / 2.0;
        assert!(
            (top - (seat.y - 0.025)).abs() < 0.02,
            "the column meets the seat: {top}"
        );
    }

    /// A seat 0.6 wide with a back and a top rail and, `drop` below it, two mirrored legs
    /// (normal x) `spread` apart held by a stretcher: a group of three boxes with a mirrored
    /// pair in it, under a group of three larger ones.
    fn seat_over_mirrored_legs(spread: f64, drop: f64) -> Shape {
        let b = |c: [f64; 3], l: [f64; 3]| Part::from_obb(Obb::axis_aligned(c.into(), l.into()));
        let leg_top = 0.45 - drop;
        let parts = vec![
            b([0.0, 0.475, 0.0], [0.6, 0.05, 0.5]),
            b([-spread / 2.0, leg_top - 0.2, 0.0], [0.04, 0.4, 0.04]),
            b([0.0, leg_top - 0.3, 0.0], [spread, 0.03, 0.03]),
            b([0.0, 0.8, -0.23], [0.6, 0.6, 0.04]),
            b([0.0, 1.12, -0.23], [0.6, 0.04, 0.04]),
        ];
        let mut h = Hierarchy::leaf(1);
        let legs = h.push(Node::Sym {
            child: 0,
            symmetry: Symmetry::Reflect {
                normal: Vec3::x(),
                point: Vec3::zeros(),
            },
            copies: vec![],
        });
        let stretcher = h.push(Node::Leaf { part: 2 });
        let base = h.push(Node::Adj {
            left: legs,
            right: stretcher,
        });
        let seat = h.push(Node::Leaf { part: 0 });
        let back = h.push(Node::Leaf { part: 3 });
        let rail = h.push(Node::Leaf { part: 4 });
        let back = h.push(Node::Adj {
            left: back,
            right: rail,
        });
        let upper = h.push(Node::Adj {
            left: seat,
            right: back,
        });
        h.root = h.push(Node::Adj {
            left: upper,
            right: base,
        });
        Shape::new("mirrored", parts, Some(h))
    }

    #[test]
    fn a_floating_mirrored_group_moves_in_its_mirror_plane_until_it_touches() {
        // The legs stand 1.2 cm outside the seat's sides, 3 cm below it: the nearest move
        // (up and inwards for one leg) is not one the other leg can follow, the move in the
        // mirror plane (straight up) is.
        let mut shape = seat_over_mirrored_legs(0.664, 0.03);
        assert_eq!(floating_boxes(&shape), 3);
        let legs_before = shape.parts[1].obb.center;
        assert_eq!(reattach(&mut shape, 0.25), 2);
        assert_eq!(floating_boxes(&shape), 0);
        let moved = shape.parts[1].obb.center - legs_before;
        assert!(moved.x.abs() < 1e-9 && moved.z.abs() < 1e-9, "{moved:?}");
        assert!((moved.y - 0.03).abs() < 0.008, "rose {}", moved.y);
        assert!((shape.parts[2].obb.center.y - (0.45 - 0.3)).abs() < 0.01);
        // Too far out to the side for the rise to bring the legs within touch, and the
        // stretcher out of reach below the seat: it stays.
        let mut wide = seat_over_mirrored_legs(0.72, 0.05);
        assert_eq!(reattach(&mut wide, 0.15), 0);
        assert_eq!(floating_boxes(&wide), 3);
    }

    #[test]
    fn a_rotation_group_moves_along_its_axis_and_a_mirrored_one_not_across_its_plane() {
        // The swivel's column and five legs (a rotation about y) under its seat.
        let swivel = swivel(0.0);
        let inst = swivel.instances();
        let (seat, base): (Vec<usize>, Vec<usize>) = (0..inst.len()).partition(|&i| inst[i].part == 0);
        let projector = symmetric_projector(&inst, &base).unwrap();
        assert!((projector.trace() - 1.0).abs() < 1e-9, "{projector}");
        // Nearest move mostly sideways: the base still may only rise, towards the seat.
        for t in [
            Vec3::new(0.1, 0.01, 0.05),
            Vec3::new(0.1, 0.0, 0.0),
            Vec3::new(0.0, 0.2, 0.0),
        ] {
            let d = symmetric_direction(&inst, &base, &seat, &projector, &t).unwrap();
            assert!((d.normalize() - Vec3::y()).norm() < 1e-6, "{t:?}: {d:?}");
        }
        // Legs mirrored across x: moves in the plane x = 0 are theirs; a mostly sideways one
        // is a width mismatch.
        let mirrored = seat_over_mirrored_legs(0.664, 0.03);
        let inst = mirrored.instances();
        let legs: Vec<usize> = (0..inst.len())
            .filter(|&i| [1, 2].contains(&inst[i].part))
            .collect();
        let rest: Vec<usize> = (0..inst.len()).filter(|&i| !legs.contains(&i)).collect();
        let projector = symmetric_projector(&inst, &legs).unwrap();
        assert!((projector.trace() - 2.0).abs() < 1e-9, "{projector}");
        let up = symmetric_direction(&inst, &legs, &rest, &projector, &Vec3::new(0.012, 0.03, 0.0)).unwrap();
        assert!(up.x.abs() < 1e-12 && up.y > 0.0, "{up:?}");
        assert!(symmetric_direction(&inst, &legs, &rest, &projector, &Vec3::new(0.05, 0.001, 0.0)).is_none());
    }

    #[test]
    fn grounding_stretches_short_legs_only_when_the_shape_does_not_stand() {
        // Two legs 6 cm short: the chair stands on the other two only.
        let mut s = chair("g", 0.25, 0.25, 0.5, 0.45);
        for i in [2, 4] {
            s.parts[i].obb.lengths.y -= 0.06;
            s.parts[i].obb.center.y += 0.03;
        }
        assert!(!stands(&s, 0.03).0);
        assert_eq!(ground(&mut s, 0.1, 0.03), 2);
        assert!(stands(&s, 0.03).0);
        for leg in &s.parts[2..] {
            assert!((leg.obb.aabb().0.y - s.parts[3].obb.aabb().0.y).abs() < 1e-9);
            // The top stays under the seat.
            assert!((leg.obb.aabb().1.y - 0.45).abs() < 1e-9);
        }
        // A chair that stands (on three legs, the short one in front) is left as it is.
        let mut fine = chair("f", 0.25, 0.25, 0.5, 0.45);
        fine.parts[5].obb.lengths.y -= 0.06;
        fine.parts[5].obb.center.y += 0.03;
        let before = fine.clone();
        assert_eq!(ground(&mut fine, 0.1, 0.03), 0);
        assert_eq!(fine, before);
    }

    /// `chair` with every part's provenance naming `source`.
    fn from_source(mut s: Shape, source: &str) -> Shape {
        for (i, p) in s.parts.iter_mut().enumerate() {
            p.provenance = Some(Provenance {
                shape: source.to_string(),
                part: i,
            });
        }
        s
    }

    #[test]
    fn a_leg_sunk_into_another_shapes_seat_is_cut_back_to_meet_its_face() {
        let mut s = from_source(chair("c", 0.3, 0.25, 0.5, 0.45), "a");
        let seat = s.parts[0].obb;
        let seat_bottom = seat.center.y - 0.025;
        // The legs come from "b" and reach 0.04 into A's seat (0.05 thick): a leg of A's own
        // sunk so stays as the data has it.
        for (k, leg) in s.parts[2..].iter_mut().enumerate() {
            leg.obb.center.y += 0.04;
            if k > 0 {
                leg.provenance.as_mut().unwrap().shape = "b#2".into();
            }
        }
        s.parts[3].provenance.as_mut().unwrap().shape = "b".into();
        let before = s.clone();
        assert_eq!(flush_seams(&mut s, 0.03), 3, "B's three legs, not A's own");
        assert_eq!(s.parts[2], before.parts[2]);
        for leg in &s.parts[3..] {
            let top = leg.obb.center.y + 0.5 * leg.obb.lengths.y;
            let bottom = leg.obb.center.y - 0.5 * leg.obb.lengths.y;
            assert!((top - seat_bottom).abs() < 1e-9, "{top} vs {seat_bottom}");
            // The foot stays on the floor: only the sunk end is cut.
            let was = before.parts[3].obb;
            assert!((bottom - (was.center.y - 0.5 * was.lengths.y)).abs() < 1e-9);
            assert!(
                (leg.obb.lengths.y - (0.45 - 0.04)).abs() < 1e-9,
                "{:?}",
                leg.obb.lengths
            );
        }
        assert_eq!(s.parts[0].obb, seat, "the larger part stays");
        assert_eq!(floating_boxes(&s), 0, "the cut legs still touch the seat");
    }

    #[test]
    fn parts_through_or_deep_inside_another_are_not_cut() {
        let b = |c: [f64; 3], l: [f64; 3]| Obb::axis_aligned(c.into(), l.into());
        let slab = b([0.0, 0.0, 0.0], [1.0, 0.1, 1.0]);
        // A post through the slab: both ends outside.
        assert!(flush_against(&b([0.0, 0.0, 0.0], [0.05, 1.0, 0.05]), &slab).is_none());
        // A short peg 80% inside: cutting would leave 20% of it.
        assert!(flush_against(&b([0.0, 0.02, 0.0], [0.05, 0.1, 0.05]), &slab).is_none());
        // Apart: nothing to cut.
        assert!(flush_against(&b([0.0, 1.0, 0.0], [0.05, 0.5, 0.05]), &slab).is_none());
        // A leg a quarter sunk: cut to the slab's top face.
        let cut = flush_against(&b([0.0, 0.2, 0.0], [0.05, 0.4, 0.05]), &slab).unwrap();
        assert!(
            (cut.center.y - 0.225).abs() < 1e-12 && (cut.lengths.y - 0.35).abs() < 1e-12,
            "{cut:?}"
        );
    }

    #[test]
    fn repeated_sources_are_one_shape() {
        assert_eq!(repeated_source_id("grass-0001#2"), "grass-0001");
        assert_eq!(repeated_source_id("grass-0001"), "grass-0001");
        assert_eq!(repeated_source_id("a#b"), "a#b");
        assert_eq!(repeated_source_id("#2"), "#2");
    }
}
