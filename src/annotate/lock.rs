//! A lock file in the dataset root so that only one instance writes a dataset.
//!
//! `<dataset>/.stemmark.lock` is created with `create_new` (so exactly one of two racing
//! instances gets it) and holds, as JSON, who holds it: process id, host name, the time it was
//! taken, and on Linux the boot id and the process start time, so that a lock left by a process
//! that died (or by a process whose id was since reused, or from before a reboot) is recognised
//! as stale and taken over. A lock taken on another host is never judged stale: its process
//! cannot be checked from here. [`DatasetLock`] removes the file when dropped.

use std::fs::OpenOptions;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

use serde::{Deserialize, Serialize};

/// Name of the lock file in the dataset root.
pub const LOCK_FILE_NAME: &str = ".stemmark.lock";

/// A lock file that cannot be read as a lock and is older than this is stale (an instance that
/// died between creating the file and writing it). A younger one may be being written.
const UNREADABLE_LOCK_GRACE: Duration = Duration::from_secs(10);

/// Who holds a dataset's lock, as written in the lock file.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct LockHolder {
    pub pid: u32,
    pub host: String,
    /// When the lock was taken, seconds since the Unix epoch.
    pub started_unix_s: u64,
    /// `/proc/sys/kernel/random/boot_id` of the holder's host (Linux).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub boot_id: Option<String>,
    /// The holder's process start time in clock ticks since boot (`/proc/<pid>/stat`, Linux).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub process_start_ticks: Option<u64>,
}

impl LockHolder {
    /// The holder record of this process.
    pub fn this_process() -> Self {
        let pid = std::process::id();
        Self {
            pid,
            host: host_name(),
            started_unix_s: SystemTime::now()
                .duration_since(SystemTime::UNIX_EPOCH)
                .map_or(0, |d| d.as_secs()),
            boot_id: boot_id(),
            process_start_ticks: process_start_ticks(pid),
        }
    }

    /// A sentence for the user, e.g. "process 4242 on host field-laptop since 2026-12-14 09:30:00 UTC".
    pub fn describe(&self) -> String {
        let since = SystemTime::UNIX_EPOCH + Duration::from_secs(self.started_unix_s);
        let since = humantime::format_rfc3339_seconds(since)
            .to_string()
            .replace('T', " ")
            .replace('Z', " UTC");
        format!("process {} on host {} since {since}", self.pid, self.host)
    }

    /// Whether the holding process is known to be gone: same host, and (Linux) another boot, no
    /// such process, or a process with that id that started at another time.
    fn is_stale(&self) -> bool {
        if self.host != host_name() {
            return false;
        }
        if let (Some(theirs), Some(ours)) = (&self.boot_id, boot_id())
            && *theirs != ours
        {
            return true;
        }
        if !cfg!(target_os = "linux") {
            return false;
        }
        if !Path::new("/proc").join(self.pid.to_string()).exists() {
            return true;
        }
        // Killed but not yet reaped by its parent: it will never write again.
        if matches!(process_state(self.pid), Some('Z' | 'X')) {
            return true;
        }
        match (self.process_start_ticks, process_start_ticks(self.pid)) {
            (Some(theirs), Some(now)) => theirs != now,
            _ => false,
        }
    }
}

/// Why a dataset could not be locked.
#[derive(Debug, thiserror::Error)]
pub enum LockError {
    #[error("the dataset is open in another instance ({}): opened read-only; lock file {}", holder.describe(), path.display())]
    Held { holder: LockHolder, path: PathBuf },
    #[error("the dataset is being opened by another instance (its lock file is being written): opened read-only; lock file {}", path.display())]
    Unreadable { path: PathBuf },
    #[error("cannot create the lock file {}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

/// The lock on one dataset, held while this value lives.
#[derive(Debug)]
pub struct DatasetLock {
    path: PathBuf,
    holder: LockHolder,
    /// The holder of the stale lock this one replaced, if any.
    taken_over: Option<LockHolder>,
}

impl DatasetLock {
    /// Takes the lock of the dataset in `root`, taking over a stale one. Fails with
    /// [`LockError::Held`] when another live instance (or this one) holds it: the caller then
    /// opens the dataset read-only and shows the error's message.
    pub fn acquire(root: &Path) -> Result<Self, LockError> {
        let path = root.join(LOCK_FILE_NAME);
        let holder = LockHolder::this_process();
        let mut bytes = serde_json::to_vec_pretty(&holder).map_err(|e| LockError::Io {
            path: path.clone(),
            source: std::io::Error::other(e),
        })?;
        bytes.push(b'\n');
        // Two rounds: the second one after removing a stale lock.
        let mut taken_over = None;
        for _ in 0..2 {
            match create_lock_file(&path, &bytes) {
                Ok(()) => {
                    return Ok(Self {
                        path,
                        holder,
                        taken_over,
                    });
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
                Err(source) => return Err(LockError::Io { path, source }),
            }
            let existing = std::fs::read(&path);
            let stale = match &existing {
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => continue,
                Err(source) => {
                    return Err(LockError::Io {
                        path: path.clone(),
                        source: std::io::Error::new(source.kind(), source.to_string()),
                    });
                }
                Ok(existing) => match serde_json::from_slice::<LockHolder>(existing) {
                    Ok(other) if !other.is_stale() => {
                        return Err(LockError::Held {
                            holder: other,
                            path,
                        });
                    }
                    Ok(other) => {
                        taken_over = Some(other);
                        true
                    }
                    Err(_) if is_older_than(&path, UNREADABLE_LOCK_GRACE) => true,
                    Err(_) => return Err(LockError::Unreadable { path }),
                },
            };
            if stale {
                tracing::info!(path = %path.display(), "taking over a stale dataset lock");
                // Remove it only if it is still the file judged stale (narrows the race with
                // another instance taking it over at the same moment).
                if std::fs::read(&path).ok() == existing.ok() {
                    let _ = std::fs::remove_file(&path);
                }
            }
        }
        match std::fs::read(&path)
            .ok()
            .and_then(|b| serde_json::from_slice::<LockHolder>(&b).ok())
        {
            Some(holder) => Err(LockError::Held { holder, path }),
            None => Err(LockError::Unreadable { path }),
        }
    }

    /// Who holds the lock of the dataset in `root` now, if anyone (stale locks included).
    pub fn holder_of(root: &Path) -> Option<LockHolder> {
        let bytes = std::fs::read(root.join(LOCK_FILE_NAME)).ok()?;
        serde_json::from_slice(&bytes).ok()
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn holder(&self) -> &LockHolder {
        &self.holder
    }

    /// Who held the stale lock this one took over (a process that had ended), if any.
    pub fn taken_over(&self) -> Option<&LockHolder> {
        self.taken_over.as_ref()
    }
}

impl Drop for DatasetLock {
    fn drop(&mut self) {
        // Remove the file only while it is still ours (someone may have judged it stale and
        // taken it over, e.g. after this host rebooted with the dataset on a shared disk).
        let ours = std::fs::read(&self.path)
            .ok()
            .and_then(|b| serde_json::from_slice::<LockHolder>(&b).ok())
            .is_some_and(|h| h == self.holder);
        if ours && let Err(e) = std::fs::remove_file(&self.path) {
            tracing::warn!(path = %self.path.display(), "cannot remove the dataset lock: {e}");
        }
    }
}

fn create_lock_file(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let mut file = OpenOptions::new().write(true).create_new(true).open(path)?;
    let written = file.write_all(bytes).and_then(|()| file.sync_all());
    if let Err(e) = written {
        let _ = std::fs::remove_file(path);
        return Err(e);
    }
    Ok(())
}

fn is_older_than(path: &Path, age: Duration) -> bool {
    std::fs::metadata(path)
        .and_then(|m| m.modified())
        .ok()
        .and_then(|t| t.elapsed().ok())
        .is_some_and(|elapsed| elapsed > age)
}

fn host_name() -> String {
    gethostname::gethostname().to_string_lossy().into_owned()
}

fn boot_id() -> Option<String> {
    let id = std::fs::read_to_string("/proc/sys/kernel/random/boot_id").ok()?;
    Some(id.trim().to_owned()).filter(|id| !id.is_empty())
}

/// Field 3 of `/proc/<pid>/stat`: the process state (`R`, `S`, `Z` for a zombie, …).
fn process_state(pid: u32) -> Option<char> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let after_name = &stat[stat.rfind(')')? + 1..];
    after_name.split_whitespace().next()?.chars().next()
}

/// Field 22 of `/proc/<pid>/stat` (start time in clock ticks since boot). The second field, the
/// command name, is in parentheses and may hold spaces, so fields are counted after its `)`.
fn process_start_ticks(pid: u32) -> Option<u64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let after_name = &stat[stat.rfind(')')? + 1..];
    // Fields 3.. follow the name; field 22 is the 20th of them.
    after_name.split_whitespace().nth(19)?.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn second_acquire_fails_and_drop_releases() {
        let dir = tempfile::tempdir().expect("tempdir");
        let lock = DatasetLock::acquire(dir.path()).expect("first");
        assert!(dir.path().join(LOCK_FILE_NAME).exists());
        let err = DatasetLock::acquire(dir.path()).expect_err("second");
        let LockError::Held { holder, .. } = &err else {
            panic!("expected Held, got {err}");
        };
        assert_eq!(holder.pid, std::process::id());
        assert!(err.to_string().contains(&holder.host));
        assert!(err.to_string().contains(LOCK_FILE_NAME));
        assert_eq!(DatasetLock::holder_of(dir.path()).as_ref(), Some(holder));
        drop(lock);
        assert!(!dir.path().join(LOCK_FILE_NAME).exists());
        let again = DatasetLock::acquire(dir.path()).expect("after release");
        drop(again);
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn this_process_is_described_and_live() {
        let me = LockHolder::this_process();
        assert!(!me.is_stale());
        assert!(me.process_start_ticks.is_some());
        assert!(me.describe().contains(" UTC"));
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn stale_locks_are_taken_over() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join(LOCK_FILE_NAME);
        let me = LockHolder::this_process();
        // A pid that cannot exist (above the kernel's pid_max limit of 2^22).
        let dead = LockHolder {
            pid: 4_194_304 + 17,
            ..me.clone()
        };
        std::fs::write(&path, serde_json::to_vec(&dead).expect("json")).expect("write");
        let lock = DatasetLock::acquire(dir.path()).expect("stale lock taken over");
        assert_eq!(lock.holder().pid, std::process::id());
        drop(lock);

        // Our own pid, but a process start time that is not ours: the pid was reused.
        let reused = LockHolder {
            process_start_ticks: me.process_start_ticks.map(|t| t + 1),
            ..me.clone()
        };
        std::fs::write(&path, serde_json::to_vec(&reused).expect("json")).expect("write");
        drop(DatasetLock::acquire(dir.path()).expect("reused pid taken over"));

        // Another boot of this host.
        let rebooted = LockHolder {
            boot_id: Some("another-boot".into()),
            ..me.clone()
        };
        std::fs::write(&path, serde_json::to_vec(&rebooted).expect("json")).expect("write");
        drop(DatasetLock::acquire(dir.path()).expect("lock from another boot taken over"));
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn a_lock_of_a_zombie_is_stale_and_its_take_over_is_told() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join(LOCK_FILE_NAME);
        // A child that has exited and is not reaped yet: a zombie, as a killed instance is
        // until its parent waits for it.
        let mut child = std::process::Command::new("true").spawn().expect("spawn");
        let pid = child.id();
        while process_state(pid) != Some('Z') {
            std::thread::sleep(Duration::from_millis(5));
        }
        let zombie = LockHolder {
            pid,
            process_start_ticks: process_start_ticks(pid),
            ..LockHolder::this_process()
        };
        std::fs::write(&path, serde_json::to_vec(&zombie).expect("json")).expect("write");
        let lock = DatasetLock::acquire(dir.path()).expect("the zombie's lock is taken over");
        assert_eq!(lock.taken_over().map(|h| h.pid), Some(pid));
        drop(lock);
        child.wait().expect("reap");
        // A lock taken without a stale one before it took nothing over.
        let fresh = DatasetLock::acquire(dir.path()).expect("fresh");
        assert!(fresh.taken_over().is_none());
    }

    #[test]
    fn a_lock_of_another_host_is_respected() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join(LOCK_FILE_NAME);
        let other = LockHolder {
            pid: 4_194_304 + 17,
            host: "some-other-host.invalid".into(),
            ..LockHolder::this_process()
        };
        std::fs::write(&path, serde_json::to_vec(&other).expect("json")).expect("write");
        let err = DatasetLock::acquire(dir.path()).expect_err("held elsewhere");
        assert!(err.to_string().contains("some-other-host.invalid"));
        assert!(path.exists(), "a refused acquire must leave the lock");
    }

    #[test]
    fn a_fresh_unreadable_lock_is_respected() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join(LOCK_FILE_NAME);
        std::fs::write(&path, b"").expect("write");
        let err = DatasetLock::acquire(dir.path()).expect_err("being written");
        assert!(matches!(err, LockError::Unreadable { .. }));
        assert!(path.exists());
    }

    #[test]
    fn drop_leaves_a_lock_taken_over_by_someone_else() {
        let dir = tempfile::tempdir().expect("tempdir");
        let lock = DatasetLock::acquire(dir.path()).expect("first");
        let other = LockHolder {
            host: "some-other-host.invalid".into(),
            ..LockHolder::this_process()
        };
        std::fs::write(lock.path(), serde_json::to_vec(&other).expect("json")).expect("write");
        drop(lock);
        assert!(dir.path().join(LOCK_FILE_NAME).exists());
    }
}
