//! The dataset's `splits.json` in the "Export split…" dialog: read into its assignment when the
//! dialog is set up for a dataset, and written from it by "Save to splits.json", each in a job.

use std::path::{Path, PathBuf};

use crate::dataset::Dataset;
use crate::export::{Split, SplitSpec, read_splits_file};

use super::super::super::actions::{JobKey, Jobs};
use super::super::super::app::Workbench;
use super::super::super::messages::Level;
use super::super::TransferDone;
use super::SplitDialog;

impl SplitDialog {
    /// Starts reading `<root>/splits.json` in a job (replacing any read in flight).
    pub(super) fn start_reading_splits(&mut self, root: PathBuf, jobs: &mut Jobs) {
        let job = jobs.spawn(
            JobKey::SplitsRead,
            "Reading splits.json",
            move |_| read_splits(&root),
            |outcome| TransferDone::SplitsRead(outcome.and_then(|r| r)).into(),
        );
        if let Err(e) = job {
            self.outcome = Some((Level::Error, e));
        }
    }

    /// Takes the splits read from `dataset`'s `splits.json` into the assignment; names of
    /// sequences the dataset does not have are left out with a warning.
    fn take_splits(&mut self, dataset: &Dataset, read: Result<Option<SplitSpec>, String>) {
        let from_file = match read {
            Ok(spec) => spec,
            Err(e) => {
                self.outcome = Some((Level::Warning, e));
                None
            }
        };
        if let Some(spec) = &from_file {
            let unknown: Vec<&str> = spec
                .splits
                .iter()
                .flat_map(|(_, names)| names.iter())
                .filter(|n| dataset.sequence(n).is_none())
                .map(String::as_str)
                .collect();
            if !unknown.is_empty() {
                self.outcome = Some((
                    Level::Warning,
                    format!(
                        "splits.json names sequences the dataset does not have ({}), left out: {}",
                        unknown.join(", "),
                        dataset.root.join(SPLITS_FILE).display()
                    ),
                ));
            }
        }
        self.assignment = assignment_of(dataset, from_file.as_ref());
    }
}

/// The splits file of a dataset, in its root folder.
pub(super) const SPLITS_FILE: &str = "splits.json";

/// Every sequence of `dataset`, in order, with its split in `spec` (`None`: not exported).
pub(super) fn assignment_of(
    dataset: &Dataset,
    spec: Option<&SplitSpec>,
) -> Vec<(String, Option<Split>)> {
    dataset
        .sequences
        .iter()
        .map(|seq| {
            let split = spec.and_then(|spec| {
                spec.splits.iter().find_map(|(split, names)| {
                    names
                        .iter()
                        .any(|n| crate::dataset::sequence_ids_match(n, seq.id()))
                        .then_some(*split)
                })
            });
            (seq.id().to_owned(), split)
        })
        .collect()
}

/// Reads `<root>/splits.json` (on a job's thread): `None` when there is none.
fn read_splits(root: &Path) -> Result<Option<SplitSpec>, String> {
    if !root.join(SPLITS_FILE).is_file() {
        return Ok(None);
    }
    read_splits_file(root).map(Some).map_err(|e| e.to_string())
}

/// Writes `spec` into `<root>/splits.json` (on a job's thread), unless a file there does not
/// read: it is kept as it is. Returns the outcome line of the dialog.
fn write_splits(root: &Path, spec: SplitSpec) -> (Level, String) {
    let path = root.join(SPLITS_FILE);
    if let Err(e) = read_splits(root) {
        return (
            Level::Error,
            format!("Not saved, the file there does not read and is kept as it is: {e}"),
        );
    }
    // Splits without a sequence are left out: an empty list would be an empty split.
    let value: serde_json::Map<String, serde_json::Value> = spec
        .splits
        .into_iter()
        .map(|(split, names)| (split.name().to_owned(), names.into()))
        .collect();
    match crate::dataset::io::write_json_atomic(&path, &value) {
        Ok(()) => (
            Level::Info,
            format!("Saved the splits into {}", path.display()),
        ),
        Err(e) => (
            Level::Error,
            format!("cannot save the splits: {e}: {}", path.display()),
        ),
    }
}

impl Workbench {
    /// The dataset's `splits.json` is read (`None`: it has none).
    pub(in crate::gui) fn splits_file_read(&mut self, read: Result<Option<SplitSpec>, String>) {
        // Only into the dataset it was read for: another may have been opened meanwhile (the
        // dialog then starts over for it when it is shown).
        match &self.doc {
            Some(doc) if self.split_dialog.root.as_deref() == Some(doc.dataset.root.as_path()) => {
                self.split_dialog.take_splits(&doc.dataset, read);
            }
            _ => self.split_dialog.root = None,
        }
    }

    /// Writes the dialog's splits into `<dataset>/splits.json` (read by `stemmark export
    /// --from-splits` and by this dialog next time), in a job.
    pub(in crate::gui) fn save_splits_file(&mut self) {
        let Some(doc) = &self.doc else { return };
        if let Some(reason) = &doc.read_only {
            self.split_dialog.outcome = Some((Level::Error, format!("Not saved: {reason}")));
            return;
        }
        if self.jobs.is_running(JobKey::SplitsSave) {
            return;
        }
        let root = doc.dataset.root.clone();
        let spec = self.split_dialog.spec();
        let job = self.jobs.spawn(
            JobKey::SplitsSave,
            "Saving splits.json",
            move |_| write_splits(&root, spec),
            |outcome| {
                TransferDone::SplitsSaved(outcome.unwrap_or_else(|e| (Level::Error, e))).into()
            },
        );
        if let Err(e) = job {
            self.split_dialog.outcome = Some((Level::Error, e));
        }
    }
}
