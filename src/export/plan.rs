//! Export plans: sequences into sequence-disjoint splits, frames left out, counts and sizes.

use std::fmt;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::dataset::{Dataset, Frame, FrameAnnotation, FrameStatus, Sequence};
use crate::export::ExportError;
use crate::export::augment::AugmentParams;

/// A split of an export.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Split {
    Train,
    Val,
    Test,
}

impl Split {
    pub const ALL: [Split; 3] = [Split::Train, Split::Val, Split::Test];

    /// `train`, `val`, `test`: the folder name and the manifest's value.
    pub fn name(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Val => "val",
            Split::Test => "test",
        }
    }
}

impl fmt::Display for Split {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Which sequences go where, as the user named them (`A-W4` or `A_W4`). Only the splits listed
/// are exported; a listed split must not be empty.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct SplitSpec {
    pub splits: Vec<(Split, Vec<String>)>,
}

impl SplitSpec {
    /// From the `--train`, `--val`, `--test` lists; `None` leaves a split out.
    pub fn new(
        train: Option<Vec<String>>,
        val: Option<Vec<String>>,
        test: Option<Vec<String>>,
    ) -> Self {
        let splits = [
            (Split::Train, train),
            (Split::Val, val),
            (Split::Test, test),
        ]
        .into_iter()
        .filter_map(|(s, list)| list.map(|l| (s, l)))
        .collect();
        Self { splits }
    }
}

/// `<dataset>/splits.json`: `{"train": ["A-W4"], "val": [], "test": ["B-W5"]}`; every key
/// optional, other keys (e.g. `schema_version`) ignored. A key given with an empty list is an
/// empty split (refused by [`plan`]).
#[derive(Clone, Debug, Default, Deserialize)]
struct SplitsFile {
    train: Option<Vec<String>>,
    val: Option<Vec<String>>,
    test: Option<Vec<String>>,
}

/// Reads `<dataset root>/splits.json`.
pub fn read_splits_file(root: &Path) -> Result<SplitSpec, ExportError> {
    let path = root.join("splits.json");
    let text = std::fs::read_to_string(&path).map_err(|e| ExportError::SplitsFile {
        path: path.clone(),
        message: e.to_string(),
    })?;
    let file: SplitsFile = serde_json::from_str(&text).map_err(|e| ExportError::SplitsFile {
        path: path.clone(),
        message: format!("{e} (expected {{\"train\": [...], \"val\": [...], \"test\": [...]}})"),
    })?;
    Ok(SplitSpec::new(file.train, file.val, file.test))
}

/// What each input pixel is stored as.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InputDtype {
    /// round(v · 255) of the value v ∈ [0, 1].
    #[default]
    Uint8,
    /// v ∈ [0, 1].
    Float32,
}

/// What an export writes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Format {
    /// Augmented samples as `.npy` plus `manifest.jsonl`.
    #[default]
    Npy,
    /// The public plantcentroids layout, whole full-resolution frames, not augmented:
    /// `<split>/<A_W4>/{rgb_undistorted,nir,label_sparse}/<frame>.png`.
    Plantcentroids,
}

/// Everything an export is asked to do besides the splits.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ExportOptions {
    pub augment: AugmentParams,
    pub dtype: InputDtype,
    pub format: Format,
    /// Export frames whose status is unlabelled or in progress too.
    pub include_unfinished: bool,
}

/// One frame to export.
#[derive(Clone, Debug, PartialEq)]
pub struct PlannedFrame {
    /// The sequence id as the dataset spells it (`A-W4`).
    pub sequence: String,
    pub frame: Frame,
    pub annotation: FrameAnnotation,
}

/// A frame left out of the export, and why.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct LeftOut {
    pub sequence: String,
    pub frame: String,
    pub status: FrameStatus,
}

/// One split of a plan.
#[derive(Clone, Debug, PartialEq)]
pub struct SplitPlan {
    pub split: Split,
    /// Sequence ids as the dataset spells them, in the order given.
    pub sequences: Vec<String>,
    pub frames: Vec<PlannedFrame>,
}

/// What an export will do, known before anything is written.
#[derive(Clone, Debug, PartialEq)]
pub struct ExportPlan {
    pub dataset_root: PathBuf,
    pub dataset_name: String,
    pub options: ExportOptions,
    pub splits: Vec<SplitPlan>,
    /// Frames not done or reviewed (empty with `include_unfinished`).
    pub left_out: Vec<LeftOut>,
}

/// Bytes of a `.npy` header for these shapes: a 128-byte header (numpy's format 1.0 pads it to a
/// multiple of 64 bytes; these shapes are short enough for 128).
const NPY_HEADER_BYTES: u64 = 128;

/// Rough size of one manifest line (its SEP lists vary), for the size estimate.
const MANIFEST_LINE_BYTES: u64 = 1200;

impl ExportPlan {
    pub fn split(&self, split: Split) -> Option<&SplitPlan> {
        self.splits.iter().find(|s| s.split == split)
    }

    /// Frames of one split (0 when the split is not exported).
    pub fn frame_count(&self, split: Split) -> usize {
        self.split(split).map_or(0, |s| s.frames.len())
    }

    /// Samples of one split: frames × samples per frame (1 per frame for plantcentroids).
    pub fn sample_count(&self, split: Split) -> usize {
        self.frame_count(split) * self.samples_per_frame()
    }

    pub fn samples_per_frame(&self) -> usize {
        match self.options.format {
            Format::Npy => self.options.augment.samples_per_frame(),
            Format::Plantcentroids => 1,
        }
    }

    pub fn total_samples(&self) -> usize {
        self.splits.iter().map(|s| s.frames.len()).sum::<usize>() * self.samples_per_frame()
    }

    /// Bytes on disk of one `.npy` sample (input, ground truth and mask, headers included).
    pub fn bytes_per_sample(&self) -> u64 {
        let side = u64::from(self.options.augment.crop_size);
        let plane = side * side;
        let input = match self.options.dtype {
            InputDtype::Uint8 => 4 * plane,
            InputDtype::Float32 => 16 * plane,
        };
        3 * NPY_HEADER_BYTES + input + 4 * plane + plane
    }

    /// The output's size in bytes. Exact for the `.npy` files; the manifest is estimated
    /// (its SEP lists vary). Plantcentroids: the source PNGs' sizes plus an uncompressed
    /// upper bound for the label images.
    pub fn estimated_bytes(&self, split: Split) -> u64 {
        let Some(plan) = self.split(split) else {
            return 0;
        };
        match self.options.format {
            Format::Npy => {
                plan.frames.len() as u64
                    * self.samples_per_frame() as u64
                    * (self.bytes_per_sample() + MANIFEST_LINE_BYTES)
            }
            Format::Plantcentroids => plan
                .frames
                .iter()
                .map(|f| {
                    let file_len = |p: &Path| std::fs::metadata(p).map_or(0, |m| m.len());
                    let label =
                        u64::from(f.annotation.image.width) * u64::from(f.annotation.image.height);
                    file_len(&f.frame.rgb) + file_len(&f.frame.nir) + label + MANIFEST_LINE_BYTES
                })
                .sum(),
        }
    }

    pub fn total_estimated_bytes(&self) -> u64 {
        self.splits
            .iter()
            .map(|s| self.estimated_bytes(s.split))
            .sum()
    }

    /// Every frame of the plan with its split, in the export's order.
    pub fn frames(&self) -> impl Iterator<Item = (Split, &PlannedFrame)> {
        self.splits
            .iter()
            .flat_map(|s| s.frames.iter().map(move |f| (s.split, f)))
    }
}

/// Plans an export of `dataset` into the splits of `spec`.
///
/// Contract: every split listed must name at least one sequence and end up with at least one
/// frame; every name must be a sequence of the dataset (`A-W4` and `A_W4` alike); no sequence
/// may be in two splits or twice in one. Unless `options.include_unfinished`, frames whose
/// status is not done or reviewed are left out and listed in [`ExportPlan::left_out`].
/// Annotations are loaded (and checked) here, so a broken file stops the plan, naming it.
pub fn plan(
    dataset: &Dataset,
    spec: &SplitSpec,
    options: &ExportOptions,
) -> Result<ExportPlan, ExportError> {
    plan_with(dataset, spec, options, &|seq, frame| {
        dataset.load_annotation(seq, frame).map_err(Into::into)
    })
}

/// [`plan`] with the annotations from `load` instead of the files: the workbench plans from
/// the annotations it holds in memory, which may be ahead of the disk by the autosave delay.
pub fn plan_with(
    dataset: &Dataset,
    spec: &SplitSpec,
    options: &ExportOptions,
    load: &dyn Fn(&Sequence, &Frame) -> Result<FrameAnnotation, ExportError>,
) -> Result<ExportPlan, ExportError> {
    options
        .augment
        .check()
        .map_err(ExportError::InvalidParams)?;
    if spec.splits.is_empty() {
        return Err(ExportError::NoSplits);
    }
    let known = dataset.sequence_ids();
    let mut taken: Vec<(String, Split)> = Vec::new();
    let mut splits = Vec::new();
    let mut left_out = Vec::new();
    for (split, names) in &spec.splits {
        if names.is_empty() {
            return Err(ExportError::EmptySplit {
                split: *split,
                why: "no sequence is listed".to_owned(),
            });
        }
        let mut plan = SplitPlan {
            split: *split,
            sequences: Vec::new(),
            frames: Vec::new(),
        };
        for name in names {
            let Some(seq) = dataset.sequence(name) else {
                return Err(ExportError::UnknownSequence {
                    name: name.clone(),
                    split: *split,
                    known: if known.is_empty() {
                        "no sequences".to_owned()
                    } else {
                        format!("sequences {known}")
                    },
                    root: dataset.root.clone(),
                });
            };
            let id = seq.id().to_owned();
            if let Some((_, first)) = taken.iter().find(|(t, _)| *t == id) {
                return Err(if first == split {
                    ExportError::DuplicateSequence {
                        name: id,
                        split: *split,
                    }
                } else {
                    ExportError::SequenceInTwoSplits {
                        name: id,
                        first: *first,
                        second: *split,
                    }
                });
            }
            taken.push((id.clone(), *split));
            for frame in &seq.frames {
                let annotation = load(seq, frame)?;
                let finished =
                    matches!(annotation.status, FrameStatus::Done | FrameStatus::Reviewed);
                if finished || options.include_unfinished {
                    plan.frames.push(PlannedFrame {
                        sequence: id.clone(),
                        frame: frame.clone(),
                        annotation,
                    });
                } else {
                    left_out.push(LeftOut {
                        sequence: id.clone(),
                        frame: frame.name.clone(),
                        status: annotation.status,
                    });
                }
            }
            plan.sequences.push(id);
        }
        if plan.frames.is_empty() {
            return Err(ExportError::EmptySplit {
                split: *split,
                why: format!(
                    "sequences {} have no frame that is done or reviewed (--include-unfinished exports the others too)",
                    plan.sequences.join(", ")
                ),
            });
        }
        splits.push(plan);
    }
    Ok(ExportPlan {
        dataset_root: dataset.root.clone(),
        dataset_name: dataset.meta.name.clone(),
        options: options.clone(),
        splits,
        left_out,
    })
}
