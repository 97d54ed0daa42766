//! Importer stub (to be written).

use super::{ImportOptions, ImportReport};
use crate::error::{Error, Result};
use std::path::Path;

/// Imports `input` into a dataset folder `out`.
pub fn import(input: &Path, _out: &Path, _opts: &ImportOptions) -> Result<ImportReport> {
    Err(Error::invalid(
        input.display().to_string(),
        "the grass importer is not built yet",
    ))
}
