//! Frame images loaded on a named background thread, neighbours prefetched, kept in an LRU cache
//! with a byte limit so that walking a 300-frame sequence keeps memory bounded. The UI only ever
//! asks the cache (a short lock) and never waits for the disk.

use std::collections::{HashMap, VecDeque};
use std::path::PathBuf;
use std::sync::mpsc::{self, Receiver, Sender};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;

use crate::annotate::FrameKey;
use crate::dataset::{Frame, FrameImage, load_frame_image};
use crate::predictions::cache::InputStamp;

use super::jobs::Repaint;

/// Name of the loader thread.
pub const THREAD_NAME: &str = "stemmark-loader";

/// Default cache limit: about 25 frames of 1296×966 RGB + NIR (8 bytes a pixel as u16).
pub const DEFAULT_CACHE_BYTES: usize = 256 << 20;

/// Bytes a decoded frame holds.
pub fn image_bytes(image: &FrameImage) -> usize {
    (image.rgb.len() + image.nir.len()) * std::mem::size_of::<u16>()
}

/// A loaded frame or why it could not be loaded.
pub type LoadResult = Result<Arc<FrameImage>, String>;

/// Least-recently-used cache of decoded frames, limited in bytes. Hand-written: a map plus a
/// recency queue is a few lines, and it needs byte weights and pinning of the frame on screen.
#[derive(Default)]
pub struct FrameCache {
    entries: HashMap<FrameKey, LoadResult>,
    /// The stamp of each entry's files, taken before they were decoded (none where the files
    /// could not be read).
    stamps: HashMap<FrameKey, InputStamp>,
    /// Least recently used first.
    order: VecDeque<FrameKey>,
    bytes: usize,
    limit: usize,
}

impl FrameCache {
    pub fn new(limit: usize) -> Self {
        Self {
            limit,
            ..Self::default()
        }
    }

    /// The entry of `key`, marked most recently used.
    pub fn get(&mut self, key: &FrameKey) -> Option<LoadResult> {
        let entry = self.entries.get(key).cloned()?;
        self.touch(key);
        Some(entry)
    }

    pub fn contains(&self, key: &FrameKey) -> bool {
        self.entries.contains_key(key)
    }

    /// Inserts and evicts the least recently used entries until the cache fits its limit; the
    /// entry just inserted is never evicted (a frame larger than the limit still shows).
    pub fn insert(&mut self, key: FrameKey, value: LoadResult) {
        self.remove(&key);
        self.bytes += weight(&value);
        self.entries.insert(key.clone(), value);
        self.order.push_back(key);
        while self.bytes > self.limit && self.order.len() > 1 {
            let Some(oldest) = self.order.pop_front() else {
                break;
            };
            if let Some(old) = self.entries.remove(&oldest) {
                self.bytes -= weight(&old);
            }
            self.stamps.remove(&oldest);
        }
    }

    /// Inserts as [`Self::insert`] does, with the stamp the files had before they were decoded.
    pub fn insert_stamped(&mut self, key: FrameKey, value: LoadResult, stamp: Option<InputStamp>) {
        self.insert(key.clone(), value);
        // The entry just inserted is never evicted.
        if let Some(stamp) = stamp {
            self.stamps.insert(key, stamp);
        }
    }

    /// Drops the entry of `key`, if any.
    pub fn remove(&mut self, key: &FrameKey) {
        if let Some(old) = self.entries.remove(key) {
            self.bytes -= weight(&old);
            self.order.retain(|k| k != key);
        }
        self.stamps.remove(key);
    }

    /// The stamp of the files the entry of `key` was decoded from.
    pub fn stamp(&self, key: &FrameKey) -> Option<&InputStamp> {
        self.stamps.get(key)
    }

    /// Bytes of the decoded images held.
    pub fn bytes(&self) -> usize {
        self.bytes
    }

    pub fn len(&self) -> usize {
        self.entries.len()
    }

    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    fn touch(&mut self, key: &FrameKey) {
        if let Some(i) = self.order.iter().position(|k| k == key) {
            self.order.remove(i);
            self.order.push_back(key.clone());
        }
    }
}

fn weight(value: &LoadResult) -> usize {
    value.as_ref().map_or(0, |image| image_bytes(image))
}

/// What to load: a frame's key and files.
#[derive(Clone, Debug)]
pub struct LoadRequest {
    pub key: FrameKey,
    pub rgb: PathBuf,
    pub nir: PathBuf,
}

impl LoadRequest {
    pub fn new(key: FrameKey, frame: &Frame) -> Self {
        Self {
            key,
            rgb: frame.rgb.clone(),
            nir: frame.nir.clone(),
        }
    }
}

/// The loader: a thread that decodes what the UI wants, the frame on screen first, then its
/// neighbours. A newer wish replaces the queue, so stepping quickly never piles up work. A
/// thread that dies is noticed at the next poll, reported and started again on the same cache.
pub struct Loader {
    cache: Arc<Mutex<FrameCache>>,
    wishes: Option<Sender<Vec<LoadRequest>>>,
    loaded: Receiver<FrameKey>,
    worker: Option<JoinHandle<()>>,
    on_loaded: Arc<dyn Fn() + Send + Sync>,
    /// The registry each frame being read is listed in.
    repaint: Repaint,
    /// The last wish, sent again to a restarted thread.
    last_wish: Vec<LoadRequest>,
    /// When the frame on screen's files were last compared with its image ([`Self::check_due`]).
    last_check: std::time::Instant,
}

/// How often the frame on screen's files are compared with the image shown.
const CHECK_EVERY: std::time::Duration = std::time::Duration::from_secs(1);

/// The channels and the handle of one loader thread.
type Started = (Sender<Vec<LoadRequest>>, Receiver<FrameKey>, JoinHandle<()>);

/// Starts a loader thread on `cache`.
fn start(
    cache: &Arc<Mutex<FrameCache>>,
    on_loaded: &Arc<dyn Fn() + Send + Sync>,
    repaint: &Repaint,
) -> std::io::Result<Started> {
    let (wishes, wish_rx) = mpsc::channel::<Vec<LoadRequest>>();
    let (loaded_tx, loaded) = mpsc::channel();
    let cache = Arc::clone(cache);
    let on_loaded = Arc::clone(on_loaded);
    let repaint = repaint.clone();
    let worker = std::thread::Builder::new()
        .name(THREAD_NAME.to_owned())
        .spawn(move || {
            let mut queue: VecDeque<LoadRequest> = VecDeque::new();
            loop {
                // Take the newest wish; block only when there is nothing to do.
                let newest = if queue.is_empty() {
                    match wish_rx.recv() {
                        Ok(w) => Some(w),
                        Err(_) => return,
                    }
                } else {
                    None
                };
                let newest = wish_rx.try_iter().last().or(newest);
                if let Some(wish) = newest {
                    queue = wish.into();
                }
                let Some(request) = queue.pop_front() else {
                    continue;
                };
                if lock(&cache).contains(&request.key) {
                    continue;
                }
                let frame = Frame {
                    name: request.key.frame.clone(),
                    rgb: request.rgb.clone(),
                    nir: request.nir.clone(),
                    annotation: PathBuf::new(),
                };
                let busy = repaint.busy(&format!("Reading frame {}", request.key));
                let started = std::time::Instant::now();
                // Stamped first: a file replaced while it is read then looks changed, not fresh.
                let stamp = InputStamp::of(&frame).ok();
                let result = load_frame_image(&frame)
                    .map(Arc::new)
                    .map_err(|e| e.to_string());
                tracing::debug!(
                    frame = %request.key,
                    ms = started.elapsed().as_secs_f64() * 1e3,
                    "frame decoded"
                );
                lock(&cache).insert_stamped(request.key.clone(), result, stamp);
                drop(busy);
                if loaded_tx.send(request.key).is_err() {
                    return;
                }
                on_loaded();
            }
        })?;
    Ok((wishes, loaded, worker))
}

impl Loader {
    /// Starts the thread; each frame it reads is listed in `repaint`'s registry while it is
    /// read, and `on_loaded` is called after each frame lands in the cache (the GUI passes a
    /// repaint request).
    pub fn spawn(
        cache_bytes: usize,
        repaint: Repaint,
        on_loaded: impl Fn() + Send + Sync + 'static,
    ) -> std::io::Result<Self> {
        let cache = Arc::new(Mutex::new(FrameCache::new(cache_bytes)));
        let on_loaded: Arc<dyn Fn() + Send + Sync> = Arc::new(on_loaded);
        let (wishes, loaded, worker) = start(&cache, &on_loaded, &repaint)?;
        Ok(Self {
            cache,
            wishes: Some(wishes),
            loaded,
            worker: Some(worker),
            on_loaded,
            repaint,
            last_wish: Vec::new(),
            last_check: std::time::Instant::now(),
        })
    }

    /// When the thread has died since the last call: starts a new one (with the last wish) and
    /// returns the message for the user.
    pub fn restart_if_dead(&mut self) -> Option<String> {
        if !self.worker.as_ref().is_some_and(JoinHandle::is_finished) {
            return None;
        }
        let how = match self.worker.take().map(JoinHandle::join) {
            Some(Err(payload)) => payload
                .downcast_ref::<&str>()
                .map(|s| (*s).to_owned())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "it panicked".to_owned()),
            _ => "it ended".to_owned(),
        };
        match start(&self.cache, &self.on_loaded, &self.repaint) {
            Ok((wishes, loaded, worker)) => {
                self.wishes = Some(wishes);
                self.loaded = loaded;
                self.worker = Some(worker);
                self.want(self.last_wish.clone());
                Some(format!(
                    "The frame loader stopped unexpectedly ({how}); it was restarted"
                ))
            }
            Err(e) => {
                self.wishes = None;
                Some(format!(
                    "The frame loader stopped unexpectedly ({how}) and cannot restart: {e}"
                ))
            }
        }
    }

    /// Asks for these frames, most wanted first (replaces the previous wish).
    pub fn want(&mut self, requests: Vec<LoadRequest>) {
        self.last_wish.clone_from(&requests);
        if let Some(wishes) = &self.wishes {
            let _ = wishes.send(requests);
        }
    }

    /// The frame if it is in the cache. Never blocks on the disk.
    pub fn get(&self, key: &FrameKey) -> Option<LoadResult> {
        lock(&self.cache).get(key)
    }

    /// Whether it is time to compare the frame on screen's files with its image again (about
    /// once a second; the caller does it).
    pub fn check_due(&mut self) -> bool {
        if self.last_check.elapsed() < CHECK_EVERY {
            return false;
        }
        self.last_check = std::time::Instant::now();
        true
    }

    /// The stamp of the files the cached image of `key` was decoded from.
    pub fn stamp(&self, key: &FrameKey) -> Option<InputStamp> {
        lock(&self.cache).stamp(key).cloned()
    }

    /// Drops the cached image of `key` and asks for the last wish again, so that a frame whose
    /// files changed is decoded anew.
    pub fn reload(&mut self, key: &FrameKey) {
        lock(&self.cache).remove(key);
        self.want(self.last_wish.clone());
    }

    /// Keys loaded since the last call.
    pub fn poll(&self) -> Vec<FrameKey> {
        self.loaded.try_iter().collect()
    }

    /// Bytes and frames held by the cache.
    pub fn cache_usage(&self) -> (usize, usize) {
        let cache = lock(&self.cache);
        (cache.bytes(), cache.len())
    }
}

impl Drop for Loader {
    fn drop(&mut self) {
        self.wishes = None;
        if let Some(worker) = self.worker.take() {
            let _ = worker.join();
        }
    }
}

/// The cache lock; a poisoned lock (a panic while inserting) still holds a consistent map.
fn lock(cache: &Mutex<FrameCache>) -> MutexGuard<'_, FrameCache> {
    cache
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn img(pixels: usize) -> LoadResult {
        Ok(Arc::new(FrameImage {
            width: pixels as u32,
            height: 1,
            bit_depth: 8,
            rgb: vec![0; pixels * 3],
            nir: vec![0; pixels],
            source_depth: [8; 2],
        }))
    }

    #[test]
    fn cache_evicts_least_recently_used_within_its_limit() {
        // Each entry weighs 8 bytes a pixel.
        let mut cache = FrameCache::new(8 * 10 * 3);
        for i in 0..3 {
            cache.insert(FrameKey::new("A", &i.to_string()), img(10));
        }
        assert_eq!(cache.len(), 3);
        assert!(cache.get(&FrameKey::new("A", "0")).is_some());
        cache.insert(FrameKey::new("A", "3"), img(10));
        assert_eq!(cache.len(), 3);
        assert!(
            cache.contains(&FrameKey::new("A", "0")),
            "recently used stays"
        );
        assert!(!cache.contains(&FrameKey::new("A", "1")), "oldest goes");
        assert!(cache.bytes() <= 8 * 10 * 3);
        // One entry larger than the limit is still kept.
        cache.insert(FrameKey::new("A", "big"), img(100));
        assert_eq!(cache.len(), 1);
    }

    #[test]
    fn a_dead_loader_thread_is_reported_and_restarted() {
        use std::sync::atomic::{AtomicBool, Ordering};
        let first = Arc::new(AtomicBool::new(true));
        let flag = Arc::clone(&first);
        let mut loader = Loader::spawn(1 << 20, Repaint::default(), move || {
            if flag.swap(false, Ordering::SeqCst) {
                panic!("decoder on fire");
            }
        })
        .unwrap();
        let request = |name: &str| LoadRequest {
            key: FrameKey::new("A", name),
            rgb: PathBuf::from(format!("/nonexistent/{name}.png")),
            nir: PathBuf::from(format!("/nonexistent/{name}.png")),
        };
        loader.want(vec![request("1")]);
        let mut message = None;
        for _ in 0..500 {
            message = loader.restart_if_dead();
            if message.is_some() {
                break;
            }
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        let message = message.unwrap();
        assert!(message.contains("decoder on fire"), "{message}");
        assert!(message.contains("restarted"), "{message}");
        // The new thread serves new wishes.
        loader.want(vec![request("2")]);
        for _ in 0..500 {
            if loader.get(&FrameKey::new("A", "2")).is_some() {
                break;
            }
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        assert!(matches!(loader.get(&FrameKey::new("A", "2")), Some(Err(_))));
        assert!(loader.restart_if_dead().is_none());
    }
}
