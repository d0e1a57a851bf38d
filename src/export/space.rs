//! Free space on the disk an export goes to, compared with the plan's estimate before anything
//! is written.

use std::path::Path;

/// Bytes free for this user on the file system that holds `path` (or, when `path` does not
/// exist yet, its nearest existing ancestor).
pub fn available_bytes(path: &Path) -> std::io::Result<u64> {
    let existing = path
        .ancestors()
        .find(|p| p.exists())
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    statvfs_available(existing)
}

#[cfg(unix)]
fn statvfs_available(path: &Path) -> std::io::Result<u64> {
    let stat = rustix::fs::statvfs(path)?;
    Ok(stat.f_bavail.saturating_mul(stat.f_frsize))
}

#[cfg(not(unix))]
fn statvfs_available(_path: &Path) -> std::io::Result<u64> {
    Err(std::io::Error::new(
        std::io::ErrorKind::Unsupported,
        "free space is not checked on this system",
    ))
}

/// Bytes of the files under `dir` (an export being resumed counts what it already wrote); 0
/// when it does not exist.
pub fn bytes_under(dir: &Path) -> u64 {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return 0;
    };
    entries
        .filter_map(Result::ok)
        .map(|entry| match entry.file_type() {
            Ok(t) if t.is_dir() => bytes_under(&entry.path()),
            Ok(t) if t.is_file() => entry.metadata().map_or(0, |m| m.len()),
            _ => 0,
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn free_space_of_a_folder_to_be_created_is_that_of_its_parent() {
        let dir = tempfile::tempdir().unwrap();
        let free = available_bytes(dir.path()).unwrap();
        assert!(free > 0);
        let later = available_bytes(&dir.path().join("not/yet")).unwrap();
        // The same file system: equal but for what other programs wrote meanwhile.
        assert!(later.abs_diff(free) < free / 2 + 1, "{free} {later}");
        std::fs::create_dir_all(dir.path().join("a")).unwrap();
        std::fs::write(dir.path().join("a/b"), [0u8; 1000]).unwrap();
        std::fs::write(dir.path().join("c"), [0u8; 24]).unwrap();
        assert_eq!(bytes_under(dir.path()), 1024);
        assert_eq!(bytes_under(&dir.path().join("none")), 0);
    }
}
