//! [`FileError`]: a file or directory operation that failed, shared by the modules' error types.

use std::path::{Path, PathBuf};

/// `{verb} {path}: {error}`, e.g. `cannot create runs/x/stats: Permission denied (os error 13)`.
///
/// Like every error of this crate, its message already says what the underlying error said, so
/// it has no `source()`: an `anyhow` chain printed with `{:#}` would repeat it.
#[derive(Debug, thiserror::Error)]
#[error("{verb} {}: {error}", path.display())]
pub struct FileError {
    /// What was attempted: `cannot create`, `cannot write`, `cannot read`, `writing`.
    pub verb: &'static str,
    pub path: PathBuf,
    pub error: std::io::Error,
}

impl FileError {
    /// A `map_err` adapter: `std::fs::write(&p, ..).map_err(FileError::to("cannot write", &p))`.
    pub fn to<'a>(verb: &'static str, path: &'a Path) -> impl FnOnce(std::io::Error) -> FileError + 'a {
        move |error| FileError { verb, path: path.to_path_buf(), error }
    }

    /// Like [`FileError::to`], usable more than once (`Fn`).
    pub fn each<'a>(verb: &'static str, path: &'a Path) -> impl Fn(std::io::Error) -> FileError + 'a {
        move |error| FileError { verb, path: path.to_path_buf(), error }
    }
}
