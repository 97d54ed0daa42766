//! SCORES: shape composition with recursive substructure priors.
//!
//! Data flows one way: [`io`] reads shapes into [`structure`] types built on [`geom`];
//! [`model`] turns forests of hierarchies into batched tensors, [`train`] fits it, and later
//! stages (compose, transfer, bench, apps) only know the stages above them.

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
