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
/// Frames of the first demo sequence generated before the workbench opens it (seconds, not
/// minutes): the examples and the first frame to annotate. The rest follows in the background
/// ([`complete_demo`]); a frame does not depend on how many frames are generated after it.
pub const DEMO_FIRST_FRAMES: usize = DEMO_ANNOTATED_FRAMES + 1;
/// In the demo folder while it holds only its first frames.
pub const DEMO_INCOMPLETE: &str = ".stemmark-demo-incomplete";
/// Files of a generated sequence that describe its whole run: the complete demo's replace the
/// first part's.
const WHOLE_RUN_FILES: [&str; 4] = [
    "sequence.json",
    "poses.csv",
    "poses_true.csv",
    "landmarks_true.csv",
];

fn demo_config() -> crate::synthetic::SynthConfig {
    crate::synthetic::SynthConfig {
        frames: DEMO_FRAMES,
        ..crate::synthetic::SynthConfig::default()
    }
}

/// Generates the first part of the demo dataset into `dir` (the first sequence's first
/// [`DEMO_FIRST_FRAMES`] frames, marked [`DEMO_INCOMPLETE`]) unless a demo is already there.
/// Generation goes to a sibling folder renamed into place at the end, so a kill never leaves
/// half a demo.
pub fn ensure_demo(dir: &Path, progress: &Progress) -> Result<(), String> {
    if dir.join("dataset.json").is_file() {
        return Ok(());
    }
    let mut first = demo_config();
    first.sequences.truncate(1);
    let kept = first.sequences.clone();
    first.fields.retain(|sequence, _| kept.contains(sequence));
    first.frames = DEMO_FIRST_FRAMES;
    let report = |done: usize, total: usize| {
        progress.done.store(done, Ordering::Relaxed);
        progress.total.store(total, Ordering::Relaxed);
    };
    let partial = generate_beside(dir, "partial", &first, &report)?;
    let mark = partial.join(DEMO_INCOMPLETE);
    std::fs::write(&mark, "the rest of the demo is being generated\n")
        .map_err(|e| format!("cannot write {}: {e}", mark.display()))?;
    if let Some(parent) = dir.parent() {
        std::fs::create_dir_all(parent)
            .map_err(|e| format!("cannot create {}: {e}", parent.display()))?;
    }
    std::fs::rename(&partial, dir)
        .map_err(|e| format!("cannot move the demo dataset into {}: {e}", dir.display()))
}

/// Whether the demo in `dir` holds only its first part ([`complete_demo`] adds the rest).
pub fn demo_incomplete(dir: &Path) -> bool {
    dir.join(DEMO_INCOMPLETE).is_file()
}

/// Generates the whole demo beside `dir` and moves into `dir` every file it lacks: the other
/// frames and sequences. Files already there stay (the annotations made meanwhile, the same
/// images), but for the files that describe a whole run ([`WHOLE_RUN_FILES`]). Safe while this
/// process has the demo open: it holds the lock, and only new files are moved in. Returns the
/// number of frames added; a kill leaves the mark, and the next start completes it again.
pub fn complete_demo(dir: &Path, progress: &dyn Fn(usize, usize)) -> Result<usize, String> {
    let rest = generate_beside(dir, "rest", &demo_config(), progress)?;
    let mut added = 0;
    move_missing(&rest, dir, &mut added)?;
    let _ = std::fs::remove_dir_all(&rest);
    let mark = dir.join(DEMO_INCOMPLETE);
    std::fs::remove_file(&mark).map_err(|e| format!("cannot remove {}: {e}", mark.display()))?;
    Ok(added)
}

/// Generates `config` into `<dir>.<extension>` (replacing what a killed run left there), with
/// only the example annotations kept.
fn generate_beside(
    dir: &Path,
    extension: &str,
    config: &crate::synthetic::SynthConfig,
    progress: &dyn Fn(usize, usize),
) -> Result<PathBuf, String> {
    let out = dir.with_extension(extension);
    if out.exists() {
        std::fs::remove_dir_all(&out)
            .map_err(|e| format!("cannot remove {}: {e}", out.display()))?;
    }
    crate::synthetic::generate_dataset(config, &out, progress)
        .map_err(|e| format!("cannot generate the demo dataset: {e}"))?;
    keep_examples_only(&out)?;
    Ok(out)
}

/// Moves each file under `from` to the same place under `into` where `into` has none (or where
/// it is one of [`WHOLE_RUN_FILES`]); counts the RGB images moved in `frames`.
fn move_missing(from: &Path, into: &Path, frames: &mut usize) -> Result<(), String> {
    let entries =
        std::fs::read_dir(from).map_err(|e| format!("cannot list {}: {e}", from.display()))?;
    for entry in entries.filter_map(Result::ok) {
        let source = entry.path();
        let target = into.join(entry.file_name());
        if source.is_dir() {
            std::fs::create_dir_all(&target)
                .map_err(|e| format!("cannot create {}: {e}", target.display()))?;
            move_missing(&source, &target, frames)?;
            continue;
        }
        let whole_run = WHOLE_RUN_FILES
            .iter()
            .any(|name| entry.file_name() == std::ffi::OsStr::new(name));
        if target.exists() && !whole_run {
            continue;
        }
        std::fs::rename(&source, &target).map_err(|e| {
            format!(
                "cannot move {} to {}: {e}",
                source.display(),
                target.display()
            )
        })?;
        if into.file_name() == Some(std::ffi::OsStr::new("rgb")) {
            *frames += 1;
        }
    }
    Ok(())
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
