//! Errors of reading, checking and writing dataset files; each names the file and the problem.

use std::fmt;
use std::path::PathBuf;

use crate::dataset::model::SCHEMA_VERSION;

/// One broken rule inside a JSON file: where (a JSON pointer) and what.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Violation {
    /// JSON pointer to the offending value, `""` for the whole document.
    pub pointer: String,
    /// What is wrong, e.g. `"abc" is not of type "number" (type)`.
    pub message: String,
}

impl Violation {
    pub fn new(pointer: impl Into<String>, message: impl Into<String>) -> Self {
        Self {
            pointer: pointer.into(),
            message: message.into(),
        }
    }
}

impl fmt::Display for Violation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.pointer.is_empty() {
            f.write_str(&self.message)
        } else {
            write!(f, "{}: {}", self.pointer, self.message)
        }
    }
}

/// A list of violations, shown joined by `; ` (at most [`Violations::SHOWN`] of them).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Violations(pub Vec<Violation>);

impl Violations {
    /// How many violations an error message spells out before it only counts the rest.
    pub const SHOWN: usize = 8;
}

impl fmt::Display for Violations {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, v) in self.0.iter().take(Self::SHOWN).enumerate() {
            if i > 0 {
                f.write_str("; ")?;
            }
            write!(f, "{v}")?;
        }
        if self.0.len() > Self::SHOWN {
            write!(f, "; and {} more", self.0.len() - Self::SHOWN)?;
        }
        Ok(())
    }
}

/// Width × height, for messages.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Size(pub u32, pub u32);

impl fmt::Display for Size {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}×{}", self.0, self.1)
    }
}

/// Everything that can go wrong reading or writing a dataset. Messages put the path last.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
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
    #[error("{what} is missing: {}", path.display())]
    Missing { what: &'static str, path: PathBuf },
    #[error("invalid JSON at line {line}, column {column}: {message} in {}", path.display())]
    Json {
        path: PathBuf,
        line: usize,
        column: usize,
        message: String,
    },
    #[error("{violations} in {}", path.display())]
    Schema {
        path: PathBuf,
        violations: Violations,
    },
    #[error("schema version {found} is newer than this build supports ({SCHEMA_VERSION}) in {}", path.display())]
    NewerSchemaVersion { path: PathBuf, found: u64 },
    #[error("schema version {found} is not supported: this build reads version {SCHEMA_VERSION} (versions start at 1) in {}", path.display())]
    UnsupportedSchemaVersion { path: PathBuf, found: u64 },
    #[error("{violations} in {}", path.display())]
    Invalid {
        path: PathBuf,
        violations: Violations,
    },
    #[error("cannot decode the image (truncated or corrupt?): {source}: {}", path.display())]
    Image {
        path: PathBuf,
        #[source]
        source: image::ImageError,
    },
    #[error("unsupported {what} image: {detail}: {}", path.display())]
    UnsupportedImage {
        what: &'static str,
        detail: String,
        path: PathBuf,
    },
    #[error("RGB and NIR images differ in size: RGB {rgb_size} in {}, NIR {nir_size} in {}", rgb.display(), nir.display())]
    RgbNirSizeMismatch {
        rgb: PathBuf,
        rgb_size: Size,
        nir: PathBuf,
        nir_size: Size,
    },
    #[error("the label image's size {label_size} differs from the RGB image's {rgb_size}: label {}, RGB {}", label.display(), rgb.display())]
    LabelSizeMismatch {
        label: PathBuf,
        label_size: Size,
        rgb: PathBuf,
        rgb_size: Size,
    },
    #[error("file name is not valid UTF-8: {}", path.display())]
    NonUtf8Name { path: PathBuf },
    #[error("not a dataset: no dataset.json, and no sequence folders with rgb_undistorted/ and nir/ (plantcentroids layout) in {}", path.display())]
    NotADataset { path: PathBuf },
    #[error("the plantcentroids layout is read-only; convert it to a native dataset to edit annotations: {}", path.display())]
    ReadOnly { path: PathBuf },
    #[error("internal error: the built-in {what} schema does not compile: {message}")]
    SchemaUnavailable { what: &'static str, message: String },
}

impl DatasetError {
    /// The file the error is about (for two-file errors, the first one named).
    pub fn path(&self) -> Option<&std::path::Path> {
        use DatasetError as E;
        match self {
            E::Read { path, .. }
            | E::Write { path, .. }
            | E::Missing { path, .. }
            | E::Json { path, .. }
            | E::Schema { path, .. }
            | E::NewerSchemaVersion { path, .. }
            | E::UnsupportedSchemaVersion { path, .. }
            | E::Invalid { path, .. }
            | E::Image { path, .. }
            | E::UnsupportedImage { path, .. }
            | E::NonUtf8Name { path }
            | E::NotADataset { path }
            | E::ReadOnly { path } => Some(path),
            E::RgbNirSizeMismatch { rgb, .. } => Some(rgb),
            E::LabelSizeMismatch { label, .. } => Some(label),
            E::SchemaUnavailable { .. } => None,
        }
    }

    /// The violations of a schema or semantic error, one per broken rule; for other errors, the
    /// error's own message as a single violation at the document root.
    pub fn violations(&self) -> Vec<Violation> {
        match self {
            DatasetError::Schema { violations, .. } | DatasetError::Invalid { violations, .. } => {
                violations.0.clone()
            }
            DatasetError::Json {
                line,
                column,
                message,
                ..
            } => vec![Violation::new(
                "",
                format!("invalid JSON at line {line}, column {column}: {message}"),
            )],
            other => vec![Violation::new("", other.to_string())],
        }
    }
}

/// An image size as error messages give it.
pub(crate) fn size_of(size: crate::dataset::model::ImageSize) -> Size {
    Size(size.width, size.height)
}
