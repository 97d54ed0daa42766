//! Reading a shape from any file format we read, chosen by the file's extension and content
//! (what `scores eval` and other commands taking "any shape" use).

use crate::error::{Error, Result};
use crate::structure::Shape;
use std::path::Path;

/// Extensions [`load_any_shape`] reads.
pub const SHAPE_EXTENSIONS: &[&str] = &["json"];

/// Whether [`load_any_shape`] reads files with this path's extension.
pub fn reads_shape_format(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| SHAPE_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()))
}

/// Reads a shape: our shape JSON.
pub fn load_any_shape(path: &Path) -> Result<Shape> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("json") => super::load_shape(path),
        _ => Err(Error::invalid(
            path.display().to_string(),
            format!(
                "cannot read this file as a shape: the name must end in {}",
                SHAPE_EXTENSIONS
                    .iter()
                    .map(|e| format!(".{e}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        )),
    }
}
