//! Part colours: a categorical palette per part, or colours by where parts came from.

use crate::io::export::Rgb;
use crate::structure::Shape;

/// Tableau 10 followed by its light companions (Tableau 20): distinct, calm colours that shade
/// well on white. Parts beyond these get golden-angle hues.
pub const PALETTE: [Rgb; 20] = [
    [0x4e, 0x79, 0xa7],
    [0xf2, 0x8e, 0x2b],
    [0xe1, 0x57, 0x59],
    [0x76, 0xb7, 0xb2],
    [0x59, 0xa1, 0x4f],
    [0xed, 0xc9, 0x48],
    [0xb0, 0x7a, 0xa1],
    [0xff, 0x9d, 0xa7],
    [0x9c, 0x75, 0x5f],
    [0xba, 0xb0, 0xac],
    [0xa0, 0xcb, 0xe8],
    [0xff, 0xbe, 0x7d],
    [0x49, 0x98, 0x94],
    [0xb6, 0x99, 0x2d],
    [0x8c, 0xd1, 0x7d],
    [0xd3, 0x72, 0x95],
    [0xd4, 0xa6, 0xc8],
    [0x79, 0x70, 0x6e],
    [0xfa, 0xbf, 0xd2],
    [0xd7, 0xb5, 0xa6],
];

/// Provenance colours: source A red, source B green, then further sources.
pub const SOURCE_COLORS: [Rgb; 8] = [
    [0xd6, 0x3a, 0x3a],
    [0x4c, 0xa6, 0x4c],
    [0xf2, 0x8e, 0x2b],
    [0xb0, 0x7a, 0xa1],
    [0xed, 0xc9, 0x48],
    [0x76, 0xb7, 0xb2],
    [0x9c, 0x75, 0x5f],
    [0xff, 0x9d, 0xa7],
];

/// Colour of parts with no source (synthesized): blue.
pub const NO_SOURCE_COLOR: Rgb = [0x4e, 0x79, 0xc7];

/// How parts are coloured.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum ColorBy {
    /// One palette colour per part index.
    #[default]
    Part,
    /// By provenance source shape: `sources[0]` red, `sources[1]` green, ...; sources not listed
    /// follow in order of first appearance; parts without provenance are blue, except in a shape
    /// that is itself listed and has no provenance at all (a source shape's own parts come from
    /// it).
    Provenance {
        /// Source shape ids in colour order.
        sources: Vec<String>,
    },
}

/// Colour number `i` of the categorical palette (any `i`).
pub fn palette_color(i: usize) -> Rgb {
    if let Some(c) = PALETTE.get(i) {
        return *c;
    }
    // Golden-angle hue steps stay distinct for many parts.
    let h = ((i - PALETTE.len()) as f64 * 137.507_764) % 360.0;
    hsv(h, 0.55, 0.85)
}

fn source_color(i: usize) -> Rgb {
    SOURCE_COLORS
        .get(i)
        .copied()
        .unwrap_or_else(|| palette_color(i + 3))
}

fn hsv(h: f64, s: f64, v: f64) -> Rgb {
    let c = v * s;
    let x = c * (1.0 - ((h / 60.0) % 2.0 - 1.0).abs());
    let (r, g, b) = match (h / 60.0) as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = v - c;
    [r, g, b].map(|t| ((t + m) * 255.0).round() as u8)
}

/// The colour of every part of `shape`, by part index.
pub fn part_colors(shape: &Shape, by: &ColorBy) -> Vec<Rgb> {
    match by {
        ColorBy::Part => (0..shape.parts.len()).map(palette_color).collect(),
        ColorBy::Provenance { sources } => {
            let mut order: Vec<&str> = sources.iter().map(String::as_str).collect();
            // A listed source drawn itself: its parts (without provenance) are its own. A shape
            // whose parts carry provenance is a result, even under a source's id (a composition
            // of one source): its parts without one are synthesised.
            let own = (order.contains(&shape.id.as_str())
                && shape.parts.iter().all(|p| p.provenance.is_none()))
            .then_some(shape.id.as_str());
            shape
                .parts
                .iter()
                .map(|p| {
                    let Some(src) = p.provenance.as_ref().map(|v| v.shape.as_str()).or(own) else {
                        return NO_SOURCE_COLOR;
                    };
                    let i = order.iter().position(|s| *s == src).unwrap_or_else(|| {
                        order.push(src);
                        order.len() - 1
                    });
                    source_color(i)
                })
                .collect()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::{Obb, Vec3};
    use crate::structure::{Part, Provenance};

    #[test]
    fn palette_colors_are_distinct() {
        let colors: Vec<Rgb> = (0..40).map(palette_color).collect();
        for i in 0..colors.len() {
            for j in 0..i {
                let d: i32 = (0..3)
                    .map(|k| (colors[i][k] as i32 - colors[j][k] as i32).abs())
                    .sum();
                assert!(
                    d > 20,
                    "colours {i} and {j} too close: {:?} {:?}",
                    colors[i],
                    colors[j]
                );
            }
        }
    }

    #[test]
    fn provenance_colors_follow_sources() {
        let part = |src: Option<&str>| Part {
            provenance: src.map(|s| Provenance {
                shape: s.into(),
                part: 0,
            }),
            ..Part::from_obb(Obb::axis_aligned(Vec3::zeros(), Vec3::repeat(1.0)))
        };
        let s = Shape::new(
            "mix",
            vec![part(Some("b")), part(None), part(Some("a")), part(Some("c"))],
            None,
        );
        let by = ColorBy::Provenance {
            sources: vec!["a".into(), "b".into()],
        };
        let c = part_colors(&s, &by);
        assert_eq!(
            c,
            vec![
                SOURCE_COLORS[1],
                NO_SOURCE_COLOR,
                SOURCE_COLORS[0],
                SOURCE_COLORS[2]
            ]
        );
        // A listed source shape's own parts take its colour.
        let a = Shape::new("a", vec![part(None)], None);
        assert_eq!(part_colors(&a, &by), vec![SOURCE_COLORS[0]]);
        // A composition of one source keeps its id, but its new part is synthesised.
        let one = Shape::new("a", vec![part(Some("a")), part(None)], None);
        assert_eq!(part_colors(&one, &by), vec![SOURCE_COLORS[0], NO_SOURCE_COLOR]);
    }
}
