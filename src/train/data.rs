//! Training samples: standalone trees (boxes + hierarchy) cut from dataset shapes.

pub use crate::model::tree::{canonical_box, refs, Tree};

use rand::Rng;

use crate::error::{Error, Result};

use crate::io::dataset::DatasetIndex;

use crate::structure::Shape;

/// The part of `index` whose shapes are of `category`; an error names the categories there
/// are when none is.
pub fn select_category(index: &DatasetIndex, category: &str) -> Result<DatasetIndex> {
    let mut out = index.clone();
    out.shapes.retain(|e| e.category.as_deref() == Some(category));
    if out.shapes.is_empty() {
        let mut cats: Vec<&str> = index
            .shapes
            .iter()
            .map(|e| e.category.as_deref().unwrap_or("(none)"))
            .collect();
        cats.sort_unstable();
        cats.dedup();
        return Err(Error::invalid(
            format!("dataset from {}", index.source),
            format!(
                "has no shape of category {category:?} (it has {})",
                cats.join(", ")
            ),
        ));
    }
    Ok(out)
}

/// Training trees of a dataset split: every shape with a hierarchy. Returns the trees and
/// the ids of shapes skipped (no hierarchy).
pub fn trees_of(shapes: &[Shape]) -> Result<(Vec<Tree>, Vec<String>)> {
    let mut trees = Vec::with_capacity(shapes.len());
    let mut skipped = Vec::new();
    for s in shapes {
        if s.hierarchy.is_none() {
            skipped.push(s.id.clone());
            continue;
        }
        trees.push(Tree::from_shape(s)?);
    }
    Ok((trees, skipped))
}

/// Fisher-Yates shuffle with our RNG (so a seed fixes the order on every platform).
pub fn shuffle<T>(v: &mut [T], rng: &mut impl Rng) {
    for i in (1..v.len()).rev() {
        v.swap(i, rng.random_range(0..=i));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::{Obb, Vec3};
    use crate::io::dataset::{IndexEntry, Split};

    #[test]
    fn canonical_box_puts_axis_one_up_and_keeps_the_points() {
        // A ShapeAssembly-style reflected leg: axis 1 along -x, axis 2 up.
        let b = Obb::from_frame(
            Vec3::new(0.3, -0.4, 0.1),
            Vec3::new(0.1, 0.7, 0.09),
            -Vec3::x(),
            Vec3::y(),
        );
        let c = canonical_box(&b);
        assert!((c.axes[0] - Vec3::y()).norm() < 1e-12);
        assert!((c.axes[1] - Vec3::z()).norm() < 1e-12);
        assert!((c.lengths - Vec3::new(0.7, 0.09, 0.1)).norm() < 1e-12);
        assert!(b.corner_distance(&c) < 1e-12);
        // Its unreflected twin gets the same 12 numbers up to the center.
        let twin = Obb::from_frame(b.center, b.lengths, Vec3::x(), Vec3::y());
        assert!(canonical_box(&twin).max_param_diff(&c) < 1e-12);
    }

    #[test]
    fn select_category_keeps_one_category_and_names_the_others() {
        let entry = |id: &str, cat: Option<&str>| IndexEntry {
            id: id.into(),
            file: format!("shapes/{id}.json"),
            split: Split::Train,
            category: cat.map(str::to_string),
            parts: 3,
        };
        let index = DatasetIndex {
            format: crate::io::dataset::INDEX_FORMAT.into(),
            version: crate::io::dataset::INDEX_VERSION,
            kind: "shapeassembly".into(),
            source: "sa".into(),
            split_rule: String::new(),
            shapes: vec![
                entry("chair-1", Some("chair")),
                entry("table-1", Some("table")),
                entry("chair-2", Some("chair")),
                entry("x", None),
            ],
            skipped: Vec::new(),
        };
        let chairs = select_category(&index, "chair").unwrap();
        let ids: Vec<&str> = chairs.shapes.iter().map(|e| e.id.as_str()).collect();
        assert_eq!(ids, ["chair-1", "chair-2"]);
        let err = select_category(&index, "lamp").unwrap_err().to_string();
        assert!(
            err.contains("\"lamp\"") && err.contains("(none), chair, table"),
            "{err}"
        );
    }
}
