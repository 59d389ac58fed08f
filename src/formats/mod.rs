//! Every file format, parsed at the edge straight into domain types, and written back.
//!
//! No later stage sees a format. Parsers take the text (or bytes) and the path it came from, so
//! that every error names the file, the line (or JSON path) and the offending value.

pub mod atomic;
pub mod avi;
pub mod brno_json;
pub mod calib_toml;
pub mod coco;
pub mod colmap;
pub mod gcp_list;
pub mod geotrax;
pub mod gt_tracks;
pub mod intrinsics;
pub mod las;
pub mod ply;
pub mod points_csv;
pub mod rle;
pub mod scene_toml;
pub mod tracks_csv;
pub mod video;

use std::path::{Path, PathBuf};
use thiserror::Error;

/// Errors of every format reader and writer.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum FormatError {
    /// A file cannot be read.
    #[error("cannot read {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A file cannot be written.
    #[error("cannot write {path}: {source}")]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A malformed line of a text file (1-based line numbers).
    #[error("line {line}: {message} (in {path})")]
    Line {
        /// The file.
        path: PathBuf,
        /// The line, from 1.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// A malformed value in a structured file (JSON path like `[3].segmentation.counts`, or a TOML key).
    #[error("{at}: {message} (in {path})")]
    Field {
        /// The file.
        path: PathBuf,
        /// Where in it (a key, a JSON path, a field).
        at: String,
        /// What is wrong.
        message: String,
    },
    /// A problem with the file as a whole.
    #[error("{message} (in {path})")]
    File {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A video that cannot be opened or read.
    #[error("video {path}: {message}")]
    Video {
        /// The video.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
}

impl FormatError {
    pub(crate) fn line(path: &Path, line: usize, message: impl Into<String>) -> Self {
        FormatError::Line {
            path: path.to_path_buf(),
            line,
            message: message.into(),
        }
    }
    pub(crate) fn field(path: &Path, at: impl Into<String>, message: impl Into<String>) -> Self {
        FormatError::Field {
            path: path.to_path_buf(),
            at: at.into(),
            message: message.into(),
        }
    }
    pub(crate) fn file(path: &Path, message: impl Into<String>) -> Self {
        FormatError::File {
            path: path.to_path_buf(),
            message: message.into(),
        }
    }
}

/// Reads a whole text file, naming it on failure.
pub fn read_text(path: &Path) -> Result<String, FormatError> {
    std::fs::read_to_string(path).map_err(|source| FormatError::Read {
        path: path.to_path_buf(),
        source,
    })
}

/// Parses one finite f64 token, naming the column on failure.
pub(crate) fn parse_f64(
    token: &str,
    column: &str,
    path: &Path,
    line: usize,
) -> Result<f64, FormatError> {
    match token.trim().parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(v) => Err(FormatError::line(
            path,
            line,
            format!("{column} = {v} is not finite"),
        )),
        Err(_) => Err(FormatError::line(
            path,
            line,
            format!("{column} = '{token}' is not a number"),
        )),
    }
}
