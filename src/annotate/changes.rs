//! What changed on disk since stemmark last saw a dataset: content fingerprints of annotation
//! files, kept in `<dataset>/.stemmark/state.json`.
//!
//! When a session opens a dataset for writing, it records a baseline of every annotation file
//! ([`ChangeState::baseline`]); the autosave worker records each file it writes. The next session
//! compares the files with that state ([`changed_files`]) and tells the user which ones another
//! program changed, added or removed meanwhile. A dataset without a state file (never opened for
//! writing by stemmark) reports nothing. The `.stemmark` folder is a dot-folder so that dataset
//! loaders and validation, which skip dot-entries, never take it for data.
//!
//! Files are compared by content (length and CRC-32), not modification time, so that copying or
//! checking out a dataset does not report every file. Before the autosave worker overwrites a
//! file it records the new content as accepted next to the old one, so a kill between the two
//! writes never makes the next session report a file stemmark wrote itself.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::dataset::io::write_atomic;
use crate::dataset::{Dataset, Layout};

/// Folder of stemmark's own state inside a dataset.
pub const STATE_DIR: &str = ".stemmark";
/// The change state file inside [`STATE_DIR`].
pub const STATE_FILE: &str = "state.json";

const STATE_VERSION: u32 = 1;

/// The content of a file, as far as change detection needs it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Fingerprint {
    pub len: u64,
    pub crc32: u32,
}

impl Fingerprint {
    pub fn of_bytes(bytes: &[u8]) -> Self {
        Self {
            len: bytes.len() as u64,
            crc32: crc32fast::hash(bytes),
        }
    }

    /// The fingerprint of a file, `None` when it does not exist.
    pub fn of_file(path: &Path) -> std::io::Result<Option<Self>> {
        match std::fs::read(path) {
            Ok(bytes) => Ok(Some(Self::of_bytes(&bytes))),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(e),
        }
    }
}

/// Why the change state could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum ChangesError {
    #[error("cannot read stemmark's state file: {source}: {}", path.display())]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("stemmark's state file is not valid: {source}: {}", path.display())]
    Parse {
        path: PathBuf,
        #[source]
        source: serde_json::Error,
    },
    #[error("cannot write stemmark's state file: {source}: {}", path.display())]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

/// Accepted fingerprints of every annotation file of one dataset, by path relative to its root
/// (`/`-separated).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ChangeState {
    schema_version: u32,
    /// One or two fingerprints per file: its last known content, and during an overwrite the
    /// content being written.
    files: BTreeMap<String, Vec<Fingerprint>>,
}

impl ChangeState {
    /// Path of the state file of the dataset in `root`.
    pub fn path(root: &Path) -> PathBuf {
        root.join(STATE_DIR).join(STATE_FILE)
    }

    /// The saved state of the dataset in `root`; `None` when it has none.
    pub fn load(root: &Path) -> Result<Option<Self>, ChangesError> {
        let path = Self::path(root);
        let bytes = match std::fs::read(&path) {
            Ok(bytes) => bytes,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(source) => return Err(ChangesError::Read { path, source }),
        };
        serde_json::from_slice(&bytes)
            .map(Some)
            .map_err(|source| ChangesError::Parse { path, source })
    }

    /// Writes the state atomically, creating `.stemmark/` if needed.
    pub fn save(&self, root: &Path) -> Result<(), ChangesError> {
        let path = Self::path(root);
        let write = || -> std::io::Result<()> {
            std::fs::create_dir_all(root.join(STATE_DIR))?;
            let bytes = serde_json::to_vec(self).map_err(std::io::Error::other)?;
            write_atomic(&path, &bytes)
        };
        write().map_err(|source| ChangesError::Write { path, source })
    }

    /// The current content of `files` (annotation files of the dataset in `root`). Missing files
    /// are left out, and so are unreadable ones (with a warning: the autosave worker reports
    /// them when it tries to write them).
    pub fn baseline(root: &Path, files: &[PathBuf]) -> Self {
        let mut state = Self {
            schema_version: STATE_VERSION,
            files: BTreeMap::new(),
        };
        for path in files {
            match Fingerprint::of_file(path) {
                Ok(Some(fingerprint)) => state.record(root, path, fingerprint),
                Ok(None) => {}
                Err(e) => tracing::warn!("cannot read {}: {e}", path.display()),
            }
        }
        state
    }

    /// Records that `path` holds `fingerprint` (after stemmark wrote it).
    pub fn record(&mut self, root: &Path, path: &Path, fingerprint: Fingerprint) {
        self.files
            .insert(relative_key(root, path), vec![fingerprint]);
    }

    /// Records that `path` is about to be overwritten with `next`: both its present content and
    /// `next` are accepted until the next record.
    pub fn record_pending(&mut self, root: &Path, path: &Path, next: Fingerprint) {
        let entry = self.files.entry(relative_key(root, path)).or_default();
        let last = entry.last().copied();
        entry.clear();
        entry.extend(last);
        if last != Some(next) {
            entry.push(next);
        }
    }

    /// The last recorded content of `path`, if any.
    pub fn fingerprint(&self, root: &Path, path: &Path) -> Option<Fingerprint> {
        self.files
            .get(&relative_key(root, path))
            .and_then(|v| v.last().copied())
    }

    /// Files of `files` whose content is none that this state accepts (changed or added), and
    /// files this state knows that are no longer there (removed), sorted.
    pub fn changed(&self, root: &Path, files: &[PathBuf]) -> Vec<PathBuf> {
        let mut changed = Vec::new();
        let mut seen = std::collections::BTreeSet::new();
        for path in files {
            let key = relative_key(root, path);
            let accepted = self.files.get(&key);
            seen.insert(key);
            let current = match Fingerprint::of_file(path) {
                Ok(Some(fingerprint)) => fingerprint,
                // Listed but gone: removed, if this state knew it.
                Ok(None) => {
                    if accepted.is_some() {
                        changed.push(path.clone());
                    }
                    continue;
                }
                Err(_) => {
                    changed.push(path.clone());
                    continue;
                }
            };
            if !accepted.is_some_and(|a| a.contains(&current)) {
                changed.push(path.clone());
            }
        }
        for key in self.files.keys().filter(|k| !seen.contains(*k)) {
            let path = root.join(key);
            if !path.exists() {
                changed.push(path);
            }
        }
        changed.sort();
        changed.dedup();
        changed
    }
}

/// Annotation files (of the listed ones) that changed since stemmark last saw the dataset in
/// `root`; empty when it never recorded a state there, or when the state cannot be read (the
/// caller cannot do better than carry on).
pub fn changed_files(root: &Path, files: &[PathBuf]) -> Vec<PathBuf> {
    match ChangeState::load(root) {
        Ok(Some(state)) => state.changed(root, files),
        Ok(None) => Vec::new(),
        Err(e) => {
            tracing::warn!("{e}");
            Vec::new()
        }
    }
}

/// The annotation files of a native dataset's frames (whether they exist or not); none for a
/// read-only layout, which stemmark never writes.
pub fn annotation_files(dataset: &Dataset) -> Vec<PathBuf> {
    if dataset.layout != Layout::Native {
        return Vec::new();
    }
    dataset
        .sequences
        .iter()
        .flat_map(|s| s.frames.iter().map(|f| f.annotation.clone()))
        .collect()
}

/// The annotation files of `dataset` that another program changed, added or removed since
/// stemmark last saved or opened it for writing (see the module docs), sorted. Call it when
/// opening a dataset, before [`super::Autosave::for_dataset`] records the new baseline.
pub fn changed_since_last_session(dataset: &Dataset) -> Vec<PathBuf> {
    changed_files(&dataset.root, &annotation_files(dataset))
}

fn relative_key(root: &Path, path: &Path) -> String {
    let relative = path.strip_prefix(root).unwrap_or(path);
    relative
        .components()
        .map(|c| c.as_os_str().to_string_lossy())
        .collect::<Vec<_>>()
        .join("/")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(path: &Path, text: &str) {
        std::fs::create_dir_all(path.parent().expect("parent")).expect("mkdir");
        std::fs::write(path, text).expect("write");
    }

    #[test]
    fn reports_changed_added_and_removed_files() {
        let dir = tempfile::tempdir().expect("tempdir");
        let root = dir.path();
        let ann = root.join("sequences/A-W4/annotations");
        let (a, b, c, d) = (
            ann.join("a.json"),
            ann.join("b.json"),
            ann.join("c.json"),
            ann.join("d.json"),
        );
        write(&a, "a");
        write(&b, "b");
        write(&c, "c");
        let files = vec![a.clone(), b.clone(), c.clone()];
        assert!(
            changed_files(root, &files).is_empty(),
            "no state: nothing to report"
        );
        ChangeState::baseline(root, &files)
            .save(root)
            .expect("save");
        assert!(changed_files(root, &files).is_empty());
        // Rewriting the same content is no change.
        write(&a, "a");
        write(&b, "b2");
        std::fs::remove_file(&c).expect("rm");
        write(&d, "d");
        let now = vec![a.clone(), b.clone(), d.clone()];
        assert_eq!(changed_files(root, &now), vec![b, c, d]);
    }

    #[test]
    fn a_pending_overwrite_accepts_both_contents() {
        let dir = tempfile::tempdir().expect("tempdir");
        let root = dir.path();
        let a = root.join("a.json");
        write(&a, "old");
        let mut state = ChangeState::baseline(root, std::slice::from_ref(&a));
        state.record_pending(root, &a, Fingerprint::of_bytes(b"new"));
        assert!(state.changed(root, std::slice::from_ref(&a)).is_empty());
        write(&a, "new");
        assert!(state.changed(root, std::slice::from_ref(&a)).is_empty());
        write(&a, "other");
        assert_eq!(
            state.changed(root, std::slice::from_ref(&a)),
            vec![a.clone()]
        );
        state.record(root, &a, Fingerprint::of_bytes(b"other"));
        state.record_pending(root, &a, Fingerprint::of_bytes(b"third"));
        write(&a, "new");
        assert_eq!(state.changed(root, std::slice::from_ref(&a)), vec![a]);
    }

    #[test]
    fn state_round_trips_and_bad_state_is_an_error() {
        let dir = tempfile::tempdir().expect("tempdir");
        let root = dir.path();
        let a = root.join("x/a.json");
        write(&a, "a");
        let state = ChangeState::baseline(root, std::slice::from_ref(&a));
        state.save(root).expect("save");
        assert_eq!(ChangeState::load(root).expect("load"), Some(state.clone()));
        assert_eq!(
            state.fingerprint(root, &a),
            Some(Fingerprint::of_bytes(b"a"))
        );
        std::fs::write(ChangeState::path(root), "{not json").expect("write");
        let err = ChangeState::load(root).expect_err("bad");
        assert!(err.to_string().contains(STATE_FILE));
        assert!(changed_files(root, &[a]).is_empty());
    }
}
