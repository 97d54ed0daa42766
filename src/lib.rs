//! SCORES: shape composition with recursive substructure priors.
//!
//! Data flows one way (ARCHITECTURE.md has the layer table, which `tests/layers.rs` checks):
//! [`io`] reads shapes into [`structure`] types built on [`geom`]; [`model`] turns forests of
//! hierarchies into batched tensors and [`train`] fits it; [`compose`] uses a trained model as
//! its prior; [`jobs`] write a command's result folder; [`bench`](mod@bench), [`apps`] and [`server`] sit
//! on top.
//!
//! Entry points:
//! - [`model::Model::load`] a trained model, then [`compose::compose_sources`] parts of several
//!   shapes with it (as often as needed), or [`jobs::compose::run_with_model`] to also write
//!   meshes, pictures and a report;
//! - [`io::load_shape`] / [`io::save_shape`], the importers in [`io`] and
//!   [`io::dataset::DatasetIndex`] for datasets;
//! - [`train::train`] to fit a model, [`bench`](mod@bench) for the paper's evaluation.

#![warn(missing_docs)]

pub mod apps;
pub mod bench;
pub mod compose;
pub mod error;
pub mod geom;
pub mod io;
pub mod jobs;
pub mod model;
pub mod plot;
pub mod render;
pub mod server;
pub mod structure;
pub mod train;
pub mod transfer;

pub use error::{Error, Result};

/// Folder of the shared datasets: `$SCORES_DATA`, else `../shared/data` beside the crate.
pub fn shared_data_dir() -> std::path::PathBuf {
    std::env::var_os("SCORES_DATA")
        .map(Into::into)
        .unwrap_or_else(|| std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data"))
}

/// The environment variable that lets tests needing the shared datasets skip when the data is
/// missing (any value). Without it such a test fails.
pub const SKIP_DATA_TESTS: &str = "SCORES_SKIP_DATA_TESTS";

/// For tests that need the shared datasets: the path of `rel` under [`shared_data_dir`] when
/// it exists. When it is missing: `None` (the test skips, saying so) if [`SKIP_DATA_TESTS`] is
/// set, else a panic naming the path, so that a test never passes without its data.
#[doc(hidden)]
pub fn shared_data_for_test(rel: &str) -> Option<std::path::PathBuf> {
    let path = shared_data_dir().join(rel);
    if path.exists() {
        return Some(path);
    }
    if std::env::var_os(SKIP_DATA_TESTS).is_some() {
        eprintln!(
            "skipped ({SKIP_DATA_TESTS} is set): {} is missing",
            path.display()
        );
        return None;
    }
    panic!(
        "{} is missing: this test needs the shared datasets (set SCORES_DATA to their folder, \
         or {SKIP_DATA_TESTS}=1 to skip the tests that need them)",
        path.display()
    );
}
