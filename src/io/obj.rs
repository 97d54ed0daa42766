//! (to be written)

use super::{ImportOptions, ImportReport};
use crate::error::{Error, Result};
use std::path::Path;

/// Imports segmented OBJ files (one group/object per part) into a dataset folder.
pub fn import(input: &Path, _out: &Path, _opts: &ImportOptions) -> Result<ImportReport> {
    Err(Error::invalid(
        input.display().to_string(),
        "the obj importer is not built yet",
    ))
}
