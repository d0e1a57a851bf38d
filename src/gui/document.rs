//! An opened dataset in the workbench: its annotations in memory, the per-frame undo histories,
//! the autosave worker and the lock. Opening runs on a background thread ([`open_dataset`]).

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};

use crate::annotate::{
    Autosave, AutosaveOptions, ChangeState, DatasetLock, Fingerprint, FrameKey, LockError, Session,
    Target, changed_files,
};
use crate::dataset::{Dataset, Frame, FrameAnnotation, FrameStatus, Sequence};

/// Where the workbench gets its dataset.
#[derive(Clone, Debug, PartialEq)]
pub enum Source {
    /// A dataset folder (ours or plantcentroids).
    Path(PathBuf),
    /// The built-in demo dataset in this folder, generated on first use.
    Demo(PathBuf),
}

/// Progress of an opening: frames generated of a total (0 of 0 while only loading).
#[derive(Debug, Default)]
pub struct Progress {
    pub done: AtomicUsize,
    pub total: AtomicUsize,
    pub loaded: AtomicUsize,
}

impl Progress {
    pub fn fraction(&self) -> Option<f32> {
        let total = self.total.load(Ordering::Relaxed);
        (total > 0).then(|| self.done.load(Ordering::Relaxed) as f32 / total as f32)
    }
}

/// One opened dataset.
pub struct Document {
    pub dataset: Dataset,
    /// Why edits are refused (plantcentroids layout, lock held by another instance), if they are.
    pub read_only: Option<String>,
    pub annotations: HashMap<FrameKey, Result<FrameAnnotation, String>>,
    pub session: Session,
    pub autosave: Option<Autosave>,
    /// Held while the document lives.
    pub lock: Option<DatasetLock>,
    /// Messages to show once the dataset is open (files changed on disk, lock held, …).
    pub notices: Vec<String>,
    /// Frames with edits the autosave worker has not confirmed yet.
    pub unsaved: std::collections::BTreeSet<FrameKey>,
    /// Frames in conflict with a file changed on disk by another program.
    pub conflicts: Vec<FrameKey>,
}

impl Document {
    pub fn name(&self) -> &str {
        &self.dataset.meta.name
    }

    pub fn key(&self, seq: usize, frame: usize) -> Option<FrameKey> {
        let sequence = self.dataset.sequences.get(seq)?;
        let f = sequence.frames.get(frame)?;
        Some(FrameKey::new(sequence.id(), &f.name))
    }

    pub fn status(&self, key: &FrameKey) -> Option<FrameStatus> {
        self.annotations
            .get(key)
            .and_then(|a| a.as_ref().ok())
            .map(|a| a.status)
    }

    /// Frames done (or reviewed) and total of sequence `seq`.
    pub fn progress(&self, seq: usize) -> (usize, usize) {
        let Some(sequence) = self.dataset.sequences.get(seq) else {
            return (0, 0);
        };
        let done = sequence
            .frames
            .iter()
            .filter(|f| {
                matches!(
                    self.status(&FrameKey::new(sequence.id(), &f.name)),
                    Some(FrameStatus::Done | FrameStatus::Reviewed)
                )
            })
            .count();
        (done, sequence.frames.len())
    }

    /// The first frame (sequence, frame) that is not done or reviewed; else the first frame.
    pub fn first_unfinished(&self) -> (usize, usize) {
        self.next_unfinished_after(None).unwrap_or((0, 0))
    }

    /// The next frame after `after` (from the start when `None`) that is not done, in dataset
    /// order.
    pub fn next_unfinished_after(&self, after: Option<(usize, usize)>) -> Option<(usize, usize)> {
        let all: Vec<(usize, usize)> = self
            .dataset
            .sequences
            .iter()
            .enumerate()
            .flat_map(|(s, seq)| (0..seq.frames.len()).map(move |f| (s, f)))
            .collect();
        let start = after
            .and_then(|a| all.iter().position(|&x| x == a).map(|i| i + 1))
            .unwrap_or(0);
        all.iter()
            .skip(start)
            .chain(all.iter().take(start))
            .copied()
            .find(|&(s, f)| {
                self.key(s, f).is_some_and(|k| {
                    !matches!(
                        self.status(&k),
                        Some(FrameStatus::Done | FrameStatus::Reviewed)
                    )
                })
            })
    }

    /// A frame's annotation as the workbench holds it (read from its file when it is not held),
    /// or why there is none.
    pub fn held_annotation(
        &self,
        seq: &Sequence,
        frame: &Frame,
    ) -> Result<FrameAnnotation, String> {
        match self.annotations.get(&FrameKey::new(seq.id(), &frame.name)) {
            Some(Ok(ann)) => Ok(ann.clone()),
            Some(Err(e)) => Err(format!(
                "the annotation of {}/{} did not load: {e}",
                seq.id(),
                frame.name
            )),
            None => self
                .dataset
                .load_annotation(seq, frame)
                .map_err(|e| e.to_string()),
        }
    }

    /// The annotation file of a frame.
    pub fn annotation_path(&self, key: &FrameKey) -> Option<PathBuf> {
        self.dataset
            .sequence(&key.sequence)?
            .frame(&key.frame)
            .map(|f| f.annotation.clone())
    }
}

/// Opens (generating the demo first when asked) on the calling thread; the GUI calls it on a
/// background thread and polls `progress`.
pub fn open_dataset(source: &Source, progress: &Progress) -> Result<Document, String> {
    let path = match source {
        Source::Path(path) => path.clone(),
        Source::Demo(dir) => {
            ensure_demo(dir, progress)?;
            dir.clone()
        }
    };
    let dataset = Dataset::open(&path).map_err(|e| e.to_string())?;
    let root = dataset.root.clone();
    let mut notices = Vec::new();
    let mut read_only = None;
    let mut lock = None;
    if dataset.is_read_only() {
        read_only = Some(
            "this plantcentroids dataset is read-only: use Save as… to convert it to stemmark's \
             format"
                .to_owned(),
        );
    } else {
        match DatasetLock::acquire(&root) {
            Ok(l) => lock = Some(l),
            Err(LockError::Held { holder, path }) => {
                read_only = Some(format!(
                    "the dataset is open in another stemmark ({}); opened read-only: {}",
                    holder.describe(),
                    path.display()
                ));
            }
            Err(e) => {
                read_only = Some(format!("cannot lock the dataset, opened read-only: {e}"));
            }
        }
    }
    let files: Vec<PathBuf> = dataset
        .sequences
        .iter()
        .flat_map(|s| s.frames.iter().map(|f| f.annotation.clone()))
        .collect();
    let mut autosave = None;
    if read_only.is_none() {
        let changed = changed_files(&root, &files);
        if !changed.is_empty() {
            let shown: Vec<String> = changed
                .iter()
                .take(5)
                .map(|p| p.strip_prefix(&root).unwrap_or(p).display().to_string())
                .collect();
            notices.push(format!(
                "{} annotation file{} changed on disk since stemmark last saw this dataset \
                 (another program or a copy): {}{}. They are shown as they are now.",
                changed.len(),
                if changed.len() == 1 { "" } else { "s" },
                shown.join(", "),
                if changed.len() > 5 { ", …" } else { "" }
            ));
        }
        let baseline = ChangeState::baseline(&root, &files);
        autosave = Some(
            Autosave::spawn(
                Target::for_dataset(&dataset),
                Some(baseline),
                AutosaveOptions::default(),
            )
            .map_err(|e| format!("cannot start the autosave thread: {e}"))?,
        );
    }
    let mut annotations = HashMap::new();
    for sequence in &dataset.sequences {
        for frame in &sequence.frames {
            let key = FrameKey::new(sequence.id(), &frame.name);
            let fingerprint = Fingerprint::of_file(&frame.annotation).ok().flatten();
            let ann = dataset
                .load_annotation(sequence, frame)
                .map_err(|e| e.to_string());
            if let Some(autosave) = &autosave {
                autosave.loaded(&key, fingerprint);
            }
            annotations.insert(key, ann);
            progress.loaded.fetch_add(1, Ordering::Relaxed);
        }
    }
    Ok(Document {
        dataset,
        read_only,
        annotations,
        session: Session::default(),
        autosave,
        lock,
        notices,
        unsaved: Default::default(),
        conflicts: Vec::new(),
    })
}

/// Frames per sequence of the demo dataset.
pub const DEMO_FRAMES: usize = 12;
/// Frames of each demo sequence that keep the generator's annotations, as examples; the others
/// start unlabelled (the generated truth is kept in `.truth/` for comparison).
pub const DEMO_ANNOTATED_FRAMES: usize = 2;

/// Generates the demo dataset into `dir` unless it is already there. Generation goes to a
/// sibling folder renamed into place at the end, so a kill never leaves half a demo.
pub fn ensure_demo(dir: &Path, progress: &Progress) -> Result<(), String> {
    if dir.join("dataset.json").is_file() {
        return Ok(());
    }
    let partial = dir.with_extension("partial");
    if partial.exists() {
        std::fs::remove_dir_all(&partial)
            .map_err(|e| format!("cannot remove {}: {e}", partial.display()))?;
    }
    let config = crate::synthetic::SynthConfig {
        frames: DEMO_FRAMES,
        ..crate::synthetic::SynthConfig::default()
    };
    let report = |done: usize, total: usize| {
        progress.done.store(done, Ordering::Relaxed);
        progress.total.store(total, Ordering::Relaxed);
    };
    crate::synthetic::generate_dataset(&config, &partial, &report)
        .map_err(|e| format!("cannot generate the demo dataset: {e}"))?;
    keep_examples_only(&partial)?;
    if let Some(parent) = dir.parent() {
        std::fs::create_dir_all(parent)
            .map_err(|e| format!("cannot create {}: {e}", parent.display()))?;
    }
    std::fs::rename(&partial, dir)
        .map_err(|e| format!("cannot move the demo dataset into {}: {e}", dir.display()))
}

/// Moves the generated annotations of every frame after the first [`DEMO_ANNOTATED_FRAMES`] of
/// each sequence into `.truth/<sequence>/`, so the demo has frames left to annotate.
fn keep_examples_only(root: &Path) -> Result<(), String> {
    let dataset = Dataset::open(root).map_err(|e| e.to_string())?;
    for sequence in &dataset.sequences {
        let truth = root.join(".truth").join(sequence.id());
        std::fs::create_dir_all(&truth)
            .map_err(|e| format!("cannot create {}: {e}", truth.display()))?;
        for frame in sequence.frames.iter().skip(DEMO_ANNOTATED_FRAMES) {
            if frame.annotation.is_file() {
                let to = truth.join(format!("{}.json", frame.name));
                std::fs::rename(&frame.annotation, &to)
                    .map_err(|e| format!("cannot move {}: {e}", frame.annotation.display()))?;
            }
        }
    }
    Ok(())
}

/// Shared handle of a progress report.
pub type SharedProgress = Arc<Progress>;
