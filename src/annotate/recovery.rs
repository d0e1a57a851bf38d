//! Edits kept outside the dataset when the workbench closes with saves that failed (a full
//! disk, a folder gone read-only): `<data folder>/recovery/<dataset>-<hash>/<sequence>/<frame>.json`,
//! in the user's data folder (`$XDG_DATA_HOME/stemmark/recovery` on Linux;
//! `STEMMARK_RECOVERY_DIR` names another), which is rarely on the disk that filled up. The next
//! opening of the dataset lists them. Each file is a valid annotation file of the frame, so it
//! can be compared with the frame's or copied over it.

use std::path::{Path, PathBuf};

use crate::annotate::FrameKey;
use crate::dataset::io::write_atomic;

/// The variable that names the recovery folder instead of the user's data folder.
pub const RECOVERY_DIR_ENV: &str = "STEMMARK_RECOVERY_DIR";
/// The file in a dataset's recovery folder that names the dataset's root.
const DATASET_NOTE: &str = "dataset.txt";

/// Where edits of every dataset are kept: `STEMMARK_RECOVERY_DIR`, else `recovery` in the
/// user's data folder; `None` when neither can be told (no home folder).
pub fn recovery_root() -> Option<PathBuf> {
    if let Some(dir) = std::env::var_os(RECOVERY_DIR_ENV).filter(|d| !d.is_empty()) {
        return Some(PathBuf::from(dir));
    }
    directories::ProjectDirs::from("org", "stemmark", "stemmark")
        .map(|dirs| dirs.data_dir().join("recovery"))
}

/// The folder of one dataset's kept edits under `root`: the dataset folder's name (letters,
/// digits, `-` and `_` kept) and a hash of its absolute path, so two datasets of one name stay
/// apart.
pub fn dataset_folder(root: &Path, dataset_root: &Path) -> PathBuf {
    let absolute = std::fs::canonicalize(dataset_root)
        .or_else(|_| std::path::absolute(dataset_root))
        .unwrap_or_else(|_| dataset_root.to_owned());
    let name: String = absolute
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .take(40)
        .collect();
    let hash = crc32fast::hash(absolute.to_string_lossy().as_bytes());
    root.join(format!("{name}-{hash:08x}"))
}

/// Keeps `bytes` (a checked annotation file) of frame `key` in `folder` (a
/// [`dataset_folder`]), beside a note naming `dataset_root`. Returns the file written.
pub fn keep(
    folder: &Path,
    dataset_root: &Path,
    key: &FrameKey,
    bytes: &[u8],
) -> std::io::Result<PathBuf> {
    let dir = folder.join(&key.sequence);
    std::fs::create_dir_all(&dir)?;
    let note = folder.join(DATASET_NOTE);
    if !note.is_file() {
        write_atomic(&note, format!("{}\n", dataset_root.display()).as_bytes())?;
    }
    let path = dir.join(format!("{}.json", key.frame));
    write_atomic(&path, bytes)?;
    Ok(path)
}

/// The edits kept in `folder` (a [`dataset_folder`]), sorted.
pub fn kept_edits(folder: &Path) -> Vec<PathBuf> {
    let Ok(sequences) = std::fs::read_dir(folder) else {
        return Vec::new();
    };
    let mut files: Vec<PathBuf> = sequences
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.is_dir())
        .filter_map(|dir| std::fs::read_dir(dir).ok())
        .flatten()
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    files.sort();
    files
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]

    use super::*;

    #[test]
    fn kept_edits_are_listed_per_dataset() {
        let dir = tempfile::tempdir().unwrap();
        let (a, b) = (dir.path().join("x/field"), dir.path().join("y/field"));
        std::fs::create_dir_all(&a).unwrap();
        std::fs::create_dir_all(&b).unwrap();
        let root = dir.path().join("recovery");
        let (fa, fb) = (dataset_folder(&root, &a), dataset_folder(&root, &b));
        assert_ne!(fa, fb, "two datasets of one name");
        assert!(
            fa.file_name()
                .unwrap()
                .to_string_lossy()
                .starts_with("field-")
        );
        let key = FrameKey::new("A-W4", "0001");
        let kept = keep(&fa, &a, &key, b"{}\n").unwrap();
        assert_eq!(kept, fa.join("A-W4/0001.json"));
        assert_eq!(kept_edits(&fa), [kept]);
        assert!(kept_edits(&fb).is_empty());
        let note = std::fs::read_to_string(fa.join(DATASET_NOTE)).unwrap();
        assert_eq!(note.trim(), a.display().to_string());
    }
}
