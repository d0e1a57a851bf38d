//! Reading and writing files so that a failed save never loses what was there (DESIGN §3).

use std::io::Write;
use std::path::Path;

use serde::Serialize;

/// Writes `bytes` to `path` atomically: a temporary file in the same folder, flushed to disk,
/// then renamed over the old file. On any error the old file is left as it was.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    write_atomic_with(path, true, |file| file.write_all(bytes))
}

/// [`write_atomic`] with the content written by `fill` into the temporary file through a buffer
/// (streamed: an export or a map of millions of plants is never whole in memory as text).
pub fn write_atomic_streamed(
    path: &Path,
    fill: impl FnOnce(&mut std::io::BufWriter<&mut std::fs::File>) -> std::io::Result<()>,
) -> std::io::Result<()> {
    write_atomic_with(path, true, |file| {
        let mut buffered = std::io::BufWriter::new(file);
        fill(&mut buffered)?;
        buffered.flush()
    })
}

/// [`write_atomic`] without flushing to disk: every reader sees the old file or the whole new
/// one, also after the writer is killed, but an operating-system crash may leave the new file
/// short. For outputs that are checked when reused and can be written again (export samples,
/// whose byte sizes the manifest records); the fsyncs would otherwise bound an export's speed.
pub fn write_atomic_unsynced(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    write_atomic_with(path, false, |file| file.write_all(bytes))
}

/// The atomic write, with the new content written by `fill` (tests make it fail half-way).
fn write_atomic_with(
    path: &Path,
    sync: bool,
    fill: impl FnOnce(&mut std::fs::File) -> std::io::Result<()>,
) -> std::io::Result<()> {
    let dir = match path.parent() {
        Some(dir) if !dir.as_os_str().is_empty() => dir,
        _ => Path::new("."),
    };
    let mut tmp = tempfile::Builder::new()
        .prefix(".stemmark-")
        .suffix(".tmp")
        .tempfile_in(dir)?;
    fill(tmp.as_file_mut())?;
    // A temporary file is created owner-only; give the new file the old file's permissions, or
    // rw-r--r-- for a new file.
    #[cfg(unix)]
    {
        let permissions = match std::fs::metadata(path) {
            Ok(old) => old.permissions(),
            Err(_) => default_permissions(),
        };
        tmp.as_file().set_permissions(permissions)?;
    }
    if sync {
        tmp.as_file().sync_all()?;
    }
    tmp.persist(path).map_err(|e| e.error)?;
    if !sync {
        return Ok(());
    }
    // Make the rename itself durable. Directories cannot be opened for syncing everywhere;
    // where they can't, the rename is still atomic.
    #[cfg(unix)]
    if let Ok(d) = std::fs::File::open(dir) {
        let _ = d.sync_all();
    }
    Ok(())
}

#[cfg(unix)]
fn default_permissions() -> std::fs::Permissions {
    use std::os::unix::fs::PermissionsExt;
    // Without a libc call there is no portable way to read the umask; 0644 is what it gives for
    // the common umask 022, and what a user expects of a data file.
    std::fs::Permissions::from_mode(0o644)
}

/// Serializes `value` as pretty JSON (with a trailing newline) and writes it atomically, streamed
/// into the file (a map or an export of millions of plants is never whole in memory as text).
pub fn write_json_atomic<T: Serialize>(path: &Path, value: &T) -> std::io::Result<()> {
    write_atomic_streamed(path, |out| write_pretty_json(out, value))
}

/// `value` as pretty JSON with a trailing newline, into `out`: the form of every JSON file this
/// program writes.
pub fn write_pretty_json(out: &mut impl Write, value: &impl Serialize) -> std::io::Result<()> {
    serde_json::to_writer_pretty(&mut *out, value).map_err(std::io::Error::other)?;
    out.write_all(b"\n")
}

/// Writes `value` as JSON into `path` atomically, creating the folder; the error names the file.
pub(crate) fn write_json(
    path: &Path,
    value: &serde_json::Value,
) -> Result<(), crate::dataset::DatasetError> {
    write_in_folder(path, || write_json_atomic(path, value))
}

/// Writes `bytes` into `path` atomically, creating the folder; the error names the file.
pub(crate) fn write_file(path: &Path, bytes: &[u8]) -> Result<(), crate::dataset::DatasetError> {
    write_in_folder(path, || write_atomic(path, bytes))
}

/// Creates `path`'s folder, then runs `write`; either's error names the file.
fn write_in_folder(
    path: &Path,
    write: impl FnOnce() -> std::io::Result<()>,
) -> Result<(), crate::dataset::DatasetError> {
    let write_error = |source| crate::dataset::DatasetError::Write {
        path: path.to_owned(),
        source,
    };
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(write_error)?;
    }
    write().map_err(write_error)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atomic_write_replaces_and_leaves_no_temp_files() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("a.json");
        write_atomic(&path, b"one").expect("write");
        write_atomic(&path, b"two").expect("write");
        assert_eq!(std::fs::read(&path).expect("read"), b"two");
        let entries: Vec<_> = std::fs::read_dir(dir.path()).expect("ls").collect();
        assert_eq!(entries.len(), 1);
    }

    /// The names in `dir`, sorted.
    fn names(dir: &Path) -> Vec<String> {
        let mut names: Vec<String> = std::fs::read_dir(dir)
            .expect("ls")
            .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        names
    }

    #[test]
    fn failed_write_keeps_old_file() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("a.json");
        write_atomic(&path, b"old content").expect("write");
        // The disk fills up half-way through the new content.
        let result = write_atomic_with(&path, true, |file| {
            file.write_all(b"new")?;
            Err(std::io::Error::other("no space left on device"))
        });
        let err = result.expect_err("the failed write is reported");
        assert!(err.to_string().contains("no space left"), "{err}");
        assert_eq!(std::fs::read(&path).expect("read"), b"old content");
        // The temporary file is gone too.
        assert_eq!(names(dir.path()), ["a.json"]);
    }

    #[test]
    fn failed_rename_keeps_old_content() {
        let dir = tempfile::tempdir().expect("tempdir");
        // A non-empty folder at the target: the rename over it fails.
        let target = dir.path().join("a.json");
        std::fs::create_dir(&target).expect("mkdir");
        std::fs::write(target.join("kept"), b"old").expect("write");
        assert!(write_atomic(&target, b"new").is_err());
        assert!(write_atomic_unsynced(&target, b"new").is_err());
        assert!(target.is_dir());
        assert_eq!(std::fs::read(target.join("kept")).expect("read"), b"old");
        assert_eq!(names(&target), ["kept"]);
        assert_eq!(names(dir.path()), ["a.json"]);
    }
}
