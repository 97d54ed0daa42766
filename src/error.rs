//! Errors for every bad input: each names the file (when there is one), the place and the problem.

use std::path::{Path, PathBuf};

/// Result alias used across the library.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// An error with enough context for a user to find and fix the input.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder that could not be read or written.
        path: PathBuf,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// A file could be read but its content is malformed.
    /// `place` says where (a line, a byte offset, a JSON path, a shape index...).
    #[error("{path}: {place}: {message}")]
    Parse {
        /// The malformed file.
        path: PathBuf,
        /// Where in the file: a line, a byte offset, a JSON path, a shape index...
        place: String,
        /// What is wrong there.
        message: String,
    },
    /// A value is well-formed but geometrically or structurally invalid
    /// (NaN, degenerate box, hierarchy that does not cover its parts...).
    #[error("{context}: {message}")]
    Invalid {
        /// What the value is or where it came from (an option, a shape, a part...).
        context: String,
        /// What is wrong with it.
        message: String,
    },
}

impl Error {
    /// An [`Error::Io`] for `path`.
    pub fn io(path: impl AsRef<Path>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.as_ref().to_path_buf(),
            source,
        }
    }

    /// An [`Error::Parse`] at `place` in the file `path`.
    pub fn parse(path: impl AsRef<Path>, place: impl Into<String>, message: impl Into<String>) -> Self {
        Error::Parse {
            path: path.as_ref().to_path_buf(),
            place: place.into(),
            message: message.into(),
        }
    }

    /// An [`Error::Invalid`] with its context and message.
    pub fn invalid(context: impl Into<String>, message: impl Into<String>) -> Self {
        Error::Invalid {
            context: context.into(),
            message: message.into(),
        }
    }

    /// Re-attributes an `Invalid` error to a place in a file, keeping other errors as they are.
    pub fn in_file(self, path: impl AsRef<Path>) -> Self {
        match self {
            Error::Invalid { context, message } => Error::parse(path, context, message),
            other => other,
        }
    }
}

/// Reads a whole file, naming it in the error.
pub fn read_file(path: impl AsRef<Path>) -> Result<Vec<u8>> {
    let path = path.as_ref();
    std::fs::read(path).map_err(|e| Error::io(path, e))
}

/// Reads a whole text file, naming it in the error.
pub fn read_text(path: impl AsRef<Path>) -> Result<String> {
    let path = path.as_ref();
    let bytes = read_file(path)?;
    String::from_utf8(bytes).map_err(|e| {
        Error::parse(
            path,
            format!("byte {}", e.utf8_error().valid_up_to()),
            "not valid UTF-8",
        )
    })
}

/// Writes a file, creating its parent folder, naming it in the error.
///
/// An existing file is overwritten in place and then cut to length, not truncated first or
/// unlinked: both of those free its disk blocks, which on ext4 mounted with `discard` (this
/// project's machines) costs milliseconds per file. Re-importing the 2459 GRASS chairs over
/// an old import took 1-8 s that way and takes 0.03 s of file writing this way.
pub fn write_file(path: impl AsRef<Path>, bytes: &[u8]) -> Result<()> {
    use std::io::Write;
    let path = path.as_ref();
    if let Some(parent) = path.parent() {
        if !parent.as_os_str().is_empty() {
            std::fs::create_dir_all(parent).map_err(|e| Error::io(parent, e))?;
        }
    }
    let mut file = std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(false)
        .open(path)
        .map_err(|e| Error::io(path, e))?;
    file.write_all(bytes)
        .and_then(|()| file.set_len(bytes.len() as u64))
        .map_err(|e| Error::io(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn write_file_replaces_longer_content() {
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("a/b.txt");
        write_file(&path, b"a much longer first version").unwrap();
        write_file(&path, b"short").unwrap();
        assert_eq!(read_text(&path).unwrap(), "short");
    }
}
