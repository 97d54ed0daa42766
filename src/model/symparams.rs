//! GRASS symmetry parameters as network inputs and back.

use crate::error::{Error, Result};
use crate::geom::{Obb, Symmetry, Vec3};
use crate::structure::{Hierarchy, Node, NodeId};

use super::config::SYM_SIZE;

/// Center of the generator of a symmetry node: the mean center of the leaf boxes under it.
/// (GRASS translations store the centroid of the generator's last copy, so encoding needs it.)
pub fn generator_center(h: &Hierarchy, boxes: &[Obb], child: NodeId) -> Vec3 {
    let parts = h.leaf_parts(child);
    if parts.is_empty() {
        return Vec3::zeros();
    }
    let sum: Vec3 = parts.iter().map(|&p| boxes[p].center).sum();
    sum / parts.len() as f64
}

/// The 8 GRASS numbers of a symmetry node.
pub fn encode(h: &Hierarchy, boxes: &[Obb], id: NodeId) -> Option<[f32; SYM_SIZE]> {
    match &h.nodes[id] {
        Node::Sym { child, symmetry, .. } => {
            let c = generator_center(h, boxes, *child);
            Some(symmetry.to_grass(&c).map(|v| v as f32))
        }
        _ => None,
    }
}

/// Decoded symmetry parameters turned into a group of the same kind and instance count as
/// `like` (the network's type and count guesses are not trusted to change the structure).
/// Directions are normalised; a degenerate direction keeps `like`'s.
pub fn decode_like(p: &[f32; SYM_SIZE], like: &Symmetry, generator_center: &Vec3) -> Symmetry {
    let dir = Vec3::new(p[1] as f64, p[2] as f64, p[3] as f64);
    let point = Vec3::new(p[4] as f64, p[5] as f64, p[6] as f64);
    let finite = dir.iter().chain(point.iter()).all(|v| v.is_finite());
    if !finite || dir.norm() < 1e-6 {
        return *like;
    }
    match *like {
        Symmetry::Reflect { normal, .. } => {
            let mut n = dir.normalize();
            // Keep the original orientation of the normal (both describe the same plane).
            if n.dot(&normal) < 0.0 {
                n = -n;
            }
            Symmetry::Reflect { normal: n, point }
        }
        Symmetry::Rotate { axis, count, .. } => {
            let mut a = dir.normalize();
            if a.dot(&axis) < 0.0 {
                a = -a;
            }
            Symmetry::Rotate {
                axis: a,
                point,
                count,
            }
        }
        Symmetry::Translate { count, .. } => {
            let _ = generator_center;
            Symmetry::Translate {
                displacement: dir,
                count,
            }
        }
    }
}

/// Decoded symmetry parameters read as GRASS does (type, count from the numbers).
pub fn decode_free(p: &[f32; SYM_SIZE], generator_center: &Vec3) -> Result<Symmetry> {
    let mut q = p.map(|v| v as f64);
    // Snap the type to the nearest code so that a slightly-off decoder output still parses.
    q[0] = q[0].round().clamp(-1.0, 1.0);
    if q[0] == -1.0 {
        q[7] = q[7].clamp(1.0 / 64.0, 0.5);
    }
    Symmetry::from_grass(&q, generator_center).map_err(|e| Error::invalid("decoded symmetry", e.to_string()))
}
