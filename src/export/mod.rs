//! Export of sequence-disjoint training, validation and test splits with the paper's augmentation (DESIGN §4.5).
//!
//! Three steps, each usable on its own (the GUI's "Export split…" dialog uses all three):
//! - [`plan`]: which sequences go to which split, which frames are left out, and how many frames,
//!   samples and bytes each split will have, before anything is written;
//! - [`augment`]: one frame into samples (downsampling, R G B NIR stacking, rotations, mirrors,
//!   seeded crops, validity mask, exact SEP transform, ground truth);
//! - [`write`]: the resumable, atomic, parallel writer of `.npy` samples and `manifest.jsonl`, or
//!   of the public plantcentroids layout, with a progress callback and a cancel flag.

pub mod augment;
pub mod plan;
pub mod space;
pub mod write;

use std::path::PathBuf;

pub use augment::{
    AugmentParams, SampleSpec, StackedImage, Transform, downsample_stack, render_sample,
    sample_specs,
};
pub use plan::{
    ExportOptions, ExportPlan, Format, InputDtype, LeftOut, PlannedFrame, Split, SplitPlan,
    SplitSpec, plan, plan_with, read_splits_file,
};
pub use write::{
    EXPORT_FILE, EXPORT_SCHEMA_VERSION, ExportSummary, MANIFEST_FILE, ManifestLine, ManifestSep,
    run_export,
};

/// Everything that can go wrong planning or writing an export. Messages put the path last.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    #[error(transparent)]
    Dataset(#[from] crate::dataset::DatasetError),
    #[error("unknown sequence {name:?} in the {split} split; the dataset has {known}: {}", root.display())]
    UnknownSequence {
        name: String,
        split: Split,
        known: String,
        root: PathBuf,
    },
    #[error(
        "sequence {name:?} is in both the {first} and the {second} split; splits must be sequence-disjoint"
    )]
    SequenceInTwoSplits {
        name: String,
        first: Split,
        second: Split,
    },
    #[error("sequence {name:?} is listed twice in the {split} split")]
    DuplicateSequence { name: String, split: Split },
    #[error("the {split} split is empty: {why}")]
    EmptySplit { split: Split, why: String },
    #[error("no split given: name sequences with --train, --val or --test, or use --from-splits")]
    NoSplits,
    #[error("invalid export parameter: {0}")]
    InvalidParams(String),
    #[error("cannot read the splits file: {message}: {}", path.display())]
    SplitsFile { path: PathBuf, message: String },
    #[error("the output folder exists and holds other files ({found}); choose an empty or new folder: {}", path.display())]
    ForeignOutput { path: PathBuf, found: String },
    #[error("the output folder holds an export with other parameters ({what} differs); choose another folder or delete it: {}", path.display())]
    DifferentExport { path: PathBuf, what: String },
    #[error("cannot write: {source}: {}", path.display())]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot read: {source}: {}", path.display())]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot render the ground truth of {sample}: {source}")]
    GroundTruth {
        sample: String,
        #[source]
        source: crate::ground_truth::GroundTruthError,
    },
    #[error("cannot encode {what}: {message}: {}", path.display())]
    Encode {
        what: &'static str,
        message: String,
        path: PathBuf,
    },
    #[error("the export was cancelled; rerun it to complete it: {}", path.display())]
    Cancelled { path: PathBuf },
}
