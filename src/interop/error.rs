//! What can go wrong converting annotations, each error naming the file last.

use std::path::{Path, PathBuf};

use crate::dataset::{DatasetError, Violation};

/// Everything that can go wrong converting. Messages put the path last.
#[derive(Debug, thiserror::Error)]
pub enum InteropError {
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    #[error("cannot read: {source}: {}", path.display())]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot write: {source}: {}", path.display())]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("not valid {format}: {message}: {}", path.display())]
    Parse {
        format: &'static str,
        message: String,
        path: PathBuf,
    },
    #[error("unsupported {format} shape {shape:?} (label {label:?}); only {supported} are supported: {}", path.display())]
    UnsupportedShape {
        format: &'static str,
        shape: String,
        label: String,
        supported: &'static str,
        path: PathBuf,
    },
    #[error("unknown class {class:?}: the dataset defines {known}: {}", path.display())]
    UnknownClass {
        class: String,
        known: String,
        path: PathBuf,
    },
    #[error("frame {frame}: {}: {}", violations.iter().map(ToString::to_string).collect::<Vec<_>>().join("; "), path.display())]
    Invalid {
        /// `<sequence>/<frame>`.
        frame: String,
        /// The imported file the frame came from.
        path: PathBuf,
        violations: Vec<Violation>,
    },
    #[error("no sequence {sequence:?} in the dataset (from {}); it has {known}", path.display())]
    UnknownSequence {
        sequence: String,
        known: String,
        path: PathBuf,
    },
    #[error("no frame {frame:?} in sequence {sequence} (image {image:?} in {})", path.display())]
    UnknownFrame {
        sequence: String,
        frame: String,
        image: String,
        path: PathBuf,
    },
    #[error("{count} frame(s) already have annotations (first: {}); pass --overwrite to replace them", first.display())]
    WouldOverwrite { count: usize, first: PathBuf },
    #[error("the output folder exists and is not empty: {}", path.display())]
    OutputNotEmpty { path: PathBuf },
}

pub(crate) fn parse_error(
    format: &'static str,
    path: &Path,
    message: impl ToString,
) -> InteropError {
    InteropError::Parse {
        format,
        message: message.to_string(),
        path: path.to_owned(),
    }
}
