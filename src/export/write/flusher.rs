//! The flusher: a thread that syncs sample files to disk as they are written, so that marking the
//! export complete waits only for the last few files.

use super::*;

/// Flushes the sample files to disk on a thread of its own while the export computes (they are
/// written unsynced for speed), so that marking the export complete, which must not reach the
/// disk before the data it vouches for, waits only for the last few files.
pub(super) struct Flusher {
    tx: Option<mpsc::Sender<PathBuf>>,
    handle: Option<std::thread::JoinHandle<Result<(), ExportError>>>,
}

impl Flusher {
    pub(super) fn spawn(out: &Path) -> Result<Self, ExportError> {
        let (tx, rx) = mpsc::channel::<PathBuf>();
        let handle = std::thread::Builder::new()
            .name("stemmark-flush".to_owned())
            .spawn(move || {
                let mut first_error = None;
                let mut folders = std::collections::BTreeSet::new();
                for path in rx {
                    let synced = std::fs::File::open(&path).and_then(|f| f.sync_all());
                    if let Err(source) = synced
                        && first_error.is_none()
                    {
                        first_error = Some(ExportError::Write {
                            path: path.clone(),
                            source,
                        });
                    }
                    if let Some(dir) = path.parent() {
                        folders.insert(dir.to_path_buf());
                    }
                }
                // Make the renames durable. Folders cannot be opened for syncing everywhere;
                // where they can't, the renames are still atomic.
                for folder in folders {
                    if let Ok(d) = std::fs::File::open(&folder) {
                        let _ = d.sync_all();
                    }
                }
                first_error.map_or(Ok(()), Err)
            })
            .map_err(|source| ExportError::Write {
                path: out.to_owned(),
                source,
            })?;
        Ok(Self {
            tx: Some(tx),
            handle: Some(handle),
        })
    }

    pub(super) fn flush(&self, path: PathBuf) {
        if let Some(tx) = &self.tx {
            // The thread only stops after `finish`; a send cannot fail before.
            let _ = tx.send(path);
        }
    }

    /// Waits until every file handed over is on disk.
    pub(super) fn finish(mut self) -> Result<(), ExportError> {
        drop(self.tx.take());
        match self.handle.take() {
            Some(handle) => handle.join().unwrap_or_else(|_| {
                Err(ExportError::Write {
                    path: PathBuf::new(),
                    source: std::io::Error::other("the flushing thread panicked"),
                })
            }),
            None => Ok(()),
        }
    }
}
