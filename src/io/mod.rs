//! Reading and writing shapes: our JSON format, importers for real datasets, mesh formats.

pub mod any;
pub mod dataset;
pub mod export;
pub mod glb;
pub mod grass;
pub mod json;
pub mod mat;
pub mod obj;
pub mod off;
pub mod partnet;
pub mod ply;
pub mod psb;
pub mod seg;
pub mod shapeassembly;
pub mod staged;
pub mod structurenet;

pub use any::{load_any_shape, reads_shape_format};
pub use dataset::{DatasetIndex, Split};
pub use json::{load_shape, save_shape};

/// Options shared by the importers.
#[derive(Debug, Clone)]
pub struct ImportOptions {
    /// Seed of the deterministic train/test split.
    pub seed: u64,
    /// Share of shapes put in the test split (importers with an official split ignore it).
    pub test_fraction: f64,
    /// Replace an existing dataset in the output folder.
    pub overwrite: bool,
    /// Which human segmentation to use (PSB: the `K` of `N_K.seg`).
    pub segmentation: Option<usize>,
    /// Restrict to / label with this category.
    pub category: Option<String>,
}

impl Default for ImportOptions {
    fn default() -> Self {
        ImportOptions {
            seed: 0,
            test_fraction: 0.2,
            overwrite: false,
            segmentation: None,
            category: None,
        }
    }
}

/// What an import did.
#[derive(Debug, Clone)]
pub struct ImportReport {
    /// The dataset index the import wrote.
    pub index: DatasetIndex,
    /// Lines for the user (duplicates dropped, per-category counts...).
    pub notes: Vec<String>,
}
