//! Where the workbench gets its dataset, and the demo dataset generated on the first run.
//! Opening itself is a [`super::jobs::Job`] around [`crate::annotate::Document::open`].

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use crate::annotate::Document;
use crate::dataset::Dataset;

/// Where the workbench gets its dataset.
#[derive(Clone, Debug, PartialEq)]
pub enum Source {
    /// A dataset folder (ours or plantcentroids).
    Path(PathBuf),
    /// The built-in demo dataset in this folder, generated on first use.
    Demo(PathBuf),
}

impl Source {
    /// How messages name it.
    pub fn describe(&self) -> String {
        match self {
            Self::Path(p) => p.display().to_string(),
            Self::Demo(p) => format!("the demo dataset in {}", p.display()),
        }
    }
}

/// Progress of an opening: frames generated of a total (0 of 0 while only loading) and
/// annotations read.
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

/// Opens (generating the demo first when asked) on the calling thread; the GUI calls it in a
/// job and polls `progress`.
pub fn open_dataset(source: &Source, progress: &Progress) -> Result<Document, String> {
    let path = match source {
        Source::Path(path) => path.clone(),
        Source::Demo(dir) => {
            ensure_demo(dir, progress)?;
            dir.clone()
        }
    };
    Document::open(&path, &progress.loaded).map_err(|e| e.to_string())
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
