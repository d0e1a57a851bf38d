//! A user's own camera folders as a dataset: `stemmark new` writes `dataset.json`,
//! `stemmark add-sequence` adds a sequence of RGB + NIR frames paired by file name (DESIGN §3).
//!
//! A sequence is planned first ([`plan_sequence`]: pairs, leftovers, sizes, every file's header
//! checked; nothing written), then written ([`add_sequence`]) into a hidden folder of the
//! dataset that is renamed into `sequences/` only when complete, so a failed add leaves the
//! dataset as it was. Frames are hard-linked (or symbolically linked, or copied) as the camera
//! wrote them (PNG, TIFF, JPEG; 8 or 16 bits); only images that hold RGB and NIR in one file are
//! split into an RGB and a NIR PNG, since the layout keeps the two apart.

mod create;
pub mod pairing;
mod plan;
pub mod probe;
mod tiff_bands;
mod write;

use std::path::{Path, PathBuf};

use crate::dataset::{DatasetError, PoseError};

pub use create::{NewDataset, create_dataset, parse_classes};
pub use pairing::{ImageFile, Pairs, pair};
pub use plan::{
    ChannelRole, FrameInput, FrameSource, PlannedFrame, SequencePlan, SequenceRequest, Transfer,
    list_images, parse_channel_map, plan_sequence,
};
pub use probe::{ImageInfo, MAX_SIDE_PX, is_image_name, probe};
pub use write::{AddedSequence, SOURCE_IMAGES_KEY, add_sequence};

/// What can stop `new` or `add-sequence`. Messages put the path last.
#[derive(Debug, thiserror::Error)]
pub enum IngestError {
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    #[error(transparent)]
    Poses(#[from] PoseError),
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
    #[error("{detail}: {}", path.display())]
    Image { detail: String, path: PathBuf },
    #[error("a dataset exists already here ({what}); add sequences to it with add-sequence: {}", path.display())]
    DatasetExists { what: &'static str, path: PathBuf },
    #[error("{message}")]
    Refused { message: String },
    #[error("no images (PNG, TIFF or JPEG) in the folder: {}", path.display())]
    NoImages { path: PathBuf },
    #[error("two images of frame {frame:?} in different formats; keep one: {} and {}", first.display(), second.display())]
    TwoFormats {
        frame: String,
        first: PathBuf,
        second: PathBuf,
    },
    #[error("no RGB image pairs with a NIR image by name ({rgb_count} RGB in {}, {nir_count} NIR in {}; first RGB {}, first NIR {})", rgb_dir.display(), nir_dir.display(), first_rgb, first_nir)]
    NothingPaired {
        rgb_dir: PathBuf,
        rgb_count: usize,
        nir_dir: PathBuf,
        nir_count: usize,
        first_rgb: String,
        first_nir: String,
    },
    #[error("RGB and NIR images of frame {frame:?} differ in size: RGB {rgb_w}×{rgb_h} in {}, NIR {nir_w}×{nir_h} in {}", rgb.display(), nir.display())]
    SizeMismatch {
        frame: String,
        rgb: PathBuf,
        rgb_w: u32,
        rgb_h: u32,
        nir: PathBuf,
        nir_w: u32,
        nir_h: u32,
    },
    #[error("sequence id {id:?} clashes with the dataset's sequence {existing:?} (\"_\" and \"-\" are the same separator): {}", path.display())]
    IdClash {
        id: String,
        existing: String,
        path: PathBuf,
    },
}

impl IngestError {
    pub(crate) fn image(path: &Path, detail: impl Into<String>) -> Self {
        IngestError::Image {
            detail: detail.into(),
            path: path.to_owned(),
        }
    }

    fn refused(message: impl Into<String>) -> Self {
        IngestError::Refused {
            message: message.into(),
        }
    }
}
