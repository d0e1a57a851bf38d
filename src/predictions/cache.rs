//! The workbench's cache of model predictions, kept inside the dataset so that a dataset opened
//! again shows what a model predicted without running it again.
//!
//! Layout: `<dataset>/.stemmark/predictions/<model key>/` is a predictions folder as
//! `stemmark predict --save-maps` writes it (`<sequence>/<frame>.json`, predictions schema v1,
//! with the likelihood map `<sequence>/<frame>.npy` beside it and a `predict.json` marker), so
//! `stemmark eval DATASET DATASET/.stemmark/predictions/<key>` scores it. The `.stemmark` folder
//! is a dot-folder, which dataset loaders and validation skip.
//!
//! The **model key** ([`ModelKey`]) is a hash of the ONNX file's bytes together with the
//! downsampling factor the SEPs are extracted at and this cache's format version: another model,
//! or the same file changed, is another folder, so its entries are never taken for the old
//! model's. Each frame's predictions file records, under `cache`, a stamp of the frame's RGB
//! and NIR files ([`InputStamp`]: length, modification time and, on Unix, status-change time,
//! all to the nanosecond) taken *before* the image was read; an entry whose stamp differs from
//! the files on disk now is stale and is predicted again. Size and times rather than a content
//! hash: hashing a sequence's images (megabytes per frame) would cost about as long as decoding
//! them, while any write to a file moves its modification time, and the status-change time,
//! which no tool can set back, also catches a file replaced by a copy with its old time.
//!
//! Writes are atomic (temporary file and rename): the map first, then the predictions file
//! that refers to it, so an entry is complete once its predictions file is there. A missing,
//! partial, unreadable or stale entry is a miss, never an error.

use std::path::{Path, PathBuf};
use std::time::UNIX_EPOCH;

use serde::{Deserialize, Serialize};

use super::{PREDICT_MARKER, PredictionsError, map_name, predictions_path};
use crate::dataset::{Frame, Predictions, SCHEMA_VERSION};
use crate::network::FramePrediction;

/// The cache's folder inside the dataset's state folder (`.stemmark`).
pub const CACHE_DIR: &str = "predictions";
/// The key of a predictions file's cache record.
const RECORD_KEY: &str = "cache";
/// Version of the cache's layout and records; a new one starts new folders.
const FORMAT: u32 = 1;

/// What a model's cache folder is named after: its ONNX bytes and how its SEPs are extracted.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct ModelKey(String);

impl ModelKey {
    /// The key of a model from its ONNX file's bytes and the downsampling factor of its maps:
    /// 64-bit FNV-1a and CRC-32 of the format version, the factor, the length and the bytes
    /// (24 hex digits).
    pub fn of(onnx: &[u8], downsample: u32) -> Self {
        let mut header = Vec::with_capacity(20);
        header.extend_from_slice(&FORMAT.to_le_bytes());
        header.extend_from_slice(&downsample.to_le_bytes());
        header.extend_from_slice(&(onnx.len() as u64).to_le_bytes());
        let fnv = fnv1a64(fnv1a64(FNV_OFFSET, &header), onnx);
        let mut crc = crc32fast::Hasher::new();
        crc.update(&header);
        crc.update(onnx);
        Self(format!("{fnv:016x}{:08x}", crc.finalize()))
    }

    pub fn as_str(&self) -> &str {
        &self.0
    }
}

const FNV_OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
const FNV_PRIME: u64 = 0x0100_0000_01b3;

fn fnv1a64(mut hash: u64, bytes: &[u8]) -> u64 {
    for &b in bytes {
        hash ^= u64::from(b);
        hash = hash.wrapping_mul(FNV_PRIME);
    }
    hash
}

/// What the cache knows of one input file.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct FileStamp {
    pub len: u64,
    /// Modification time, nanoseconds since 1970 (`None` where the system gives none).
    pub modified_ns: Option<u64>,
    /// Unix status-change time (ctime), nanoseconds since 1970; `None` elsewhere.
    pub changed_ns: Option<i64>,
}

impl FileStamp {
    /// The stamp of a file (links followed: the file the frame's image is read from).
    pub fn of(path: &Path) -> std::io::Result<Self> {
        let meta = std::fs::metadata(path)?;
        let modified_ns = meta
            .modified()
            .ok()
            .and_then(|t| t.duration_since(UNIX_EPOCH).ok())
            .and_then(|d| u64::try_from(d.as_nanos()).ok());
        #[cfg(unix)]
        let changed_ns = {
            use std::os::unix::fs::MetadataExt;
            meta.ctime()
                .checked_mul(1_000_000_000)
                .and_then(|ns| ns.checked_add(meta.ctime_nsec()))
        };
        #[cfg(not(unix))]
        let changed_ns = None;
        Ok(Self {
            len: meta.len(),
            modified_ns,
            changed_ns,
        })
    }
}

/// The stamp of a frame's input files.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct InputStamp {
    pub rgb: FileStamp,
    pub nir: FileStamp,
}

impl InputStamp {
    /// Take it before reading the images: a file changed after the stamp then makes the entry
    /// stale instead of wrongly fresh.
    pub fn of(frame: &Frame) -> std::io::Result<Self> {
        Ok(Self {
            rgb: FileStamp::of(&frame.rgb)?,
            nir: FileStamp::of(&frame.nir)?,
        })
    }
}

/// The cache record in a predictions file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct Record {
    format: u32,
    model_key: String,
    input: InputStamp,
    map_width: usize,
    map_height: usize,
    /// How long the inference took when the entry was made.
    inference_ms: f64,
    /// CRC-32 of the map's values and of the predictions file's SEP list as written, so a map
    /// swapped or edited at the same size, or a list edited beside its map, is not taken for
    /// the model's (an entry without them, from before they were written, is stale).
    #[serde(default)]
    map_crc32: Option<u32>,
    #[serde(default)]
    seps_crc32: Option<u32>,
}

/// CRC-32 of a map's values, little-endian, in row order.
fn map_crc32(map: &ndarray::Array2<f32>) -> u32 {
    let mut crc = crc32fast::Hasher::new();
    for v in map {
        crc.update(&v.to_le_bytes());
    }
    crc.finalize()
}

/// CRC-32 of a SEP list as JSON (floats written shortest-exact, so a list read back hashes the
/// same).
fn seps_crc32(seps: &[crate::dataset::ScoredSep]) -> Option<u32> {
    serde_json::to_vec(seps)
        .ok()
        .map(|bytes| crc32fast::hash(&bytes))
}

/// A frame's prediction read from the cache.
#[derive(Clone, Debug)]
pub struct Cached {
    /// The map as stored; the SEPs extracted from it again (DESIGN §4.3, a few milliseconds), so
    /// they are exactly those of the inference that made the entry.
    pub prediction: FramePrediction,
    pub inference_ms: f64,
    /// The stamp of the frame's files the entry was made from (equal to theirs now).
    pub input: InputStamp,
}

/// Why the cache has no fresh entry for a frame.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Miss {
    /// No entry.
    Absent,
    /// An entry for other input files (or another model's, or an older format's).
    Stale(&'static str),
    /// An entry that cannot be read (cut short, edited, map missing); the text says why.
    Unreadable(String),
}

/// The cache folder of the model whose key is `key` in the dataset at `dataset_root`.
pub fn model_cache_dir(dataset_root: &Path, key: &str) -> PathBuf {
    dataset_root
        .join(crate::annotate::changes::STATE_DIR)
        .join(CACHE_DIR)
        .join(key)
}

/// One model's cache in one dataset. Cheap to clone, safe to use from any thread.
#[derive(Clone, Debug)]
pub struct PredictionCache {
    dir: PathBuf,
    key: ModelKey,
    /// How the marker and predictions files name the model.
    origin: String,
}

impl PredictionCache {
    /// The cache of the model with `key` (named `origin`) in the dataset at `dataset_root`.
    pub fn new(dataset_root: &Path, key: ModelKey, origin: &str) -> Self {
        let dir = model_cache_dir(dataset_root, key.as_str());
        Self {
            dir,
            key,
            origin: origin.to_owned(),
        }
    }

    /// The model's folder: a predictions folder `stemmark eval` reads.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    pub fn key(&self) -> &ModelKey {
        &self.key
    }

    /// The frame's prediction when a fresh entry holds it.
    pub fn lookup(&self, sequence: &str, frame: &Frame) -> Result<Cached, Miss> {
        let path = predictions_path(&self.dir, sequence, &frame.name);
        if !path.is_file() {
            return Err(Miss::Absent);
        }
        let unreadable = |e: &dyn std::fmt::Display| Miss::Unreadable(e.to_string());
        let predictions = crate::dataset::load_predictions(&path).map_err(|e| unreadable(&e))?;
        let record: Record = predictions
            .extra
            .get(RECORD_KEY)
            .cloned()
            .ok_or(Miss::Stale("no cache record"))
            .and_then(|v| serde_json::from_value(v).map_err(|e| unreadable(&e)))?;
        if record.format != FORMAT {
            return Err(Miss::Stale("another cache format"));
        }
        if record.model_key != self.key.as_str() {
            return Err(Miss::Stale("another model"));
        }
        let now = InputStamp::of(frame).map_err(|e| unreadable(&e))?;
        if now != record.input {
            return Err(Miss::Stale("the frame's files changed"));
        }
        let downsample = predictions.downsample;
        if !(downsample >= 1.0 && downsample.fract() == 0.0 && downsample <= f64::from(u16::MAX)) {
            return Err(Miss::Unreadable(format!("downsampling {downsample}")));
        }
        let expected = map_name(sequence, &frame.name);
        if predictions.source.as_deref() != Some(expected.as_str()) {
            return Err(Miss::Unreadable("the entry names no map of its own".into()));
        }
        let map = crate::map_io::read_map(&self.dir.join(&expected)).map_err(|e| unreadable(&e))?;
        if map.dim() != (record.map_height, record.map_width) {
            return Err(Miss::Unreadable(format!(
                "the map is {:?}, the record says {}×{}",
                map.dim(),
                record.map_width,
                record.map_height
            )));
        }
        if record.map_crc32 != Some(map_crc32(&map))
            || record.seps_crc32.is_none()
            || record.seps_crc32 != seps_crc32(&predictions.seps)
        {
            return Err(Miss::Stale(
                "the entry's map or SEP list differs from what was written",
            ));
        }
        let seps = crate::detection::extract_seps_full_res(map.view(), downsample)
            .map_err(|e| unreadable(&e))?;
        Ok(Cached {
            prediction: FramePrediction {
                map,
                downsample: downsample as u32,
                seps,
            },
            inference_ms: record.inference_ms,
            input: record.input,
        })
    }

    /// Keeps a frame's prediction, made from the input files as they were at `stamp`.
    pub fn store(
        &self,
        sequence: &str,
        frame: &Frame,
        stamp: &InputStamp,
        prediction: &FramePrediction,
        inference_ms: f64,
    ) -> Result<(), PredictionsError> {
        let marker = self.dir.join(PREDICT_MARKER);
        if !marker.is_file() {
            std::fs::create_dir_all(&self.dir).map_err(|source| PredictionsError::Write {
                path: self.dir.clone(),
                source,
            })?;
            let content = serde_json::json!({
                "kind": "stemmark-gui-cache",
                "model": self.origin,
                "model_key": self.key.as_str(),
                "downsample": prediction.downsample,
            });
            super::write_marker(&self.dir, PREDICT_MARKER, &content)?;
        }
        let source = super::write_map(&self.dir, sequence, &frame.name, &prediction.map)?;
        let (map_height, map_width) = prediction.map.dim();
        let seps: Vec<crate::dataset::ScoredSep> = prediction
            .seps
            .iter()
            .map(crate::detection::Detection::scored_sep)
            .collect();
        let record = Record {
            format: FORMAT,
            model_key: self.key.as_str().to_owned(),
            input: stamp.clone(),
            map_width,
            map_height,
            inference_ms,
            map_crc32: Some(map_crc32(&prediction.map)),
            seps_crc32: seps_crc32(&seps),
        };
        let mut extra = crate::dataset::Extra::new();
        extra.insert("model".to_owned(), self.origin.clone().into());
        extra.insert(
            RECORD_KEY.to_owned(),
            serde_json::to_value(&record).map_err(|e| PredictionsError::Write {
                path: self.dir.clone(),
                source: std::io::Error::other(e),
            })?,
        );
        let predictions = Predictions {
            schema_version: SCHEMA_VERSION,
            sequence: sequence.to_owned(),
            frame: frame.name.clone(),
            downsample: f64::from(prediction.downsample),
            source: Some(source),
            seps,
            extra,
        };
        super::write_predictions(&self.dir, &predictions)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]

    use super::*;
    use crate::geometry::Point;
    use ndarray::Array2;

    /// A frame of 8×6 black RGB and NIR PNGs in `dir`.
    fn frame(dir: &Path) -> Frame {
        let frame = Frame {
            name: "f1".into(),
            rgb: dir.join("f1_rgb.png"),
            nir: dir.join("f1_nir.png"),
            annotation: dir.join("f1.json"),
        };
        image::RgbImage::new(8, 6).save(&frame.rgb).unwrap();
        image::GrayImage::new(8, 6).save(&frame.nir).unwrap();
        frame
    }

    /// A 4×3 map (downsampling 2) with one blob, and its SEPs.
    fn prediction() -> FramePrediction {
        let mut map = Array2::<f32>::from_elem((3, 4), 0.01);
        map[[1, 2]] = 0.9;
        map[[1, 1]] = 0.4;
        let seps = crate::detection::extract_seps_full_res(map.view(), 2.0).unwrap();
        assert_eq!(seps.len(), 1);
        FramePrediction {
            map,
            downsample: 2,
            seps,
        }
    }

    fn cache(root: &Path, onnx: &[u8]) -> PredictionCache {
        PredictionCache::new(root, ModelKey::of(onnx, 2), "m.onnx")
    }

    #[test]
    fn an_entry_is_read_back_as_it_was_stored() {
        let dir = tempfile::tempdir().unwrap();
        let frame = frame(dir.path());
        let cache = cache(dir.path(), b"model one");
        assert_eq!(cache.lookup("A-W4", &frame).unwrap_err(), Miss::Absent);
        let stamp = InputStamp::of(&frame).unwrap();
        let stored = prediction();
        cache.store("A-W4", &frame, &stamp, &stored, 12.5).unwrap();
        let read = cache.lookup("A-W4", &frame).unwrap();
        assert_eq!(read.prediction.map, stored.map);
        assert_eq!(read.prediction.seps, stored.seps);
        assert_eq!(read.prediction.downsample, 2);
        assert_eq!(read.inference_ms, 12.5);
        // A standard predictions folder: the marker, the predictions file and its map.
        let seq = cache.dir().join("A-W4");
        assert!(cache.dir().join(PREDICT_MARKER).is_file());
        assert!(seq.join("f1.npy").is_file());
        let file = crate::dataset::load_predictions(&seq.join("f1.json")).unwrap();
        assert_eq!(file.source.as_deref(), Some("A-W4/f1.npy"));
        let sep = file.seps.first().unwrap();
        let expected = stored.seps.first().unwrap().position;
        assert!(Point::new(sep.x, sep.y).distance(expected) < 1e-9);
        assert!(
            cache
                .dir()
                .starts_with(dir.path().join(".stemmark").join(CACHE_DIR))
        );
    }

    #[test]
    fn another_model_or_downsampling_is_another_key_and_folder() {
        let a = ModelKey::of(b"model one", 2);
        assert_eq!(a, ModelKey::of(b"model one", 2), "stable");
        assert_eq!(a.as_str().len(), 24);
        assert_ne!(a, ModelKey::of(b"model onf", 2), "one byte changed");
        assert_ne!(a, ModelKey::of(b"model one ", 2), "one byte added");
        assert_ne!(a, ModelKey::of(b"model one", 4), "another downsampling");

        let dir = tempfile::tempdir().unwrap();
        let frame = frame(dir.path());
        let one = cache(dir.path(), b"model one");
        let stamp = InputStamp::of(&frame).unwrap();
        one.store("A-W4", &frame, &stamp, &prediction(), 1.0)
            .unwrap();
        let changed = cache(dir.path(), b"model onf");
        assert_ne!(changed.dir(), one.dir());
        assert_eq!(changed.lookup("A-W4", &frame).unwrap_err(), Miss::Absent);
        // An entry moved into another model's folder is not taken for that model's.
        std::fs::create_dir_all(changed.dir()).unwrap();
        std::fs::rename(one.dir().join("A-W4"), changed.dir().join("A-W4")).unwrap();
        assert_eq!(
            changed.lookup("A-W4", &frame).unwrap_err(),
            Miss::Stale("another model")
        );
    }

    #[test]
    fn a_touched_or_rewritten_frame_file_makes_the_entry_stale() {
        let dir = tempfile::tempdir().unwrap();
        let frame = frame(dir.path());
        let cache = cache(dir.path(), b"model");
        let fresh = |cache: &PredictionCache| cache.lookup("A-W4", &frame).is_ok();
        let store = |cache: &PredictionCache| {
            let stamp = InputStamp::of(&frame).unwrap();
            cache
                .store("A-W4", &frame, &stamp, &prediction(), 1.0)
                .unwrap();
        };
        store(&cache);
        assert!(fresh(&cache));
        // The NIR file touched (its modification time set back an hour, its bytes the same).
        let nir = std::fs::File::options()
            .write(true)
            .open(&frame.nir)
            .unwrap();
        let earlier = std::time::SystemTime::now() - std::time::Duration::from_secs(3600);
        nir.set_modified(earlier).unwrap();
        drop(nir);
        assert_eq!(
            cache.lookup("A-W4", &frame).unwrap_err(),
            Miss::Stale("the frame's files changed")
        );
        store(&cache);
        assert!(fresh(&cache));
        // The RGB file rewritten with other pixels of the same size.
        image::RgbImage::from_pixel(8, 6, image::Rgb([9, 9, 9]))
            .save(&frame.rgb)
            .unwrap();
        assert!(!fresh(&cache));
        store(&cache);
        // A frame file gone: a miss, not an error.
        std::fs::remove_file(&frame.rgb).unwrap();
        assert!(matches!(
            cache.lookup("A-W4", &frame),
            Err(Miss::Unreadable(_))
        ));
    }

    #[test]
    fn a_partial_entry_is_a_miss() {
        let dir = tempfile::tempdir().unwrap();
        let frame = frame(dir.path());
        let cache = cache(dir.path(), b"model");
        let stamp = InputStamp::of(&frame).unwrap();
        cache
            .store("A-W4", &frame, &stamp, &prediction(), 1.0)
            .unwrap();
        let map = cache.dir().join("A-W4").join("f1.npy");
        let bytes = std::fs::read(&map).unwrap();
        std::fs::write(&map, bytes.get(..bytes.len() - 4).unwrap()).unwrap();
        assert!(matches!(
            cache.lookup("A-W4", &frame),
            Err(Miss::Unreadable(_))
        ));
        std::fs::remove_file(&map).unwrap();
        assert!(matches!(
            cache.lookup("A-W4", &frame),
            Err(Miss::Unreadable(_))
        ));
        std::fs::write(cache.dir().join("A-W4").join("f1.json"), b"{").unwrap();
        assert!(matches!(
            cache.lookup("A-W4", &frame),
            Err(Miss::Unreadable(_))
        ));
    }
    #[test]
    fn a_map_swapped_or_a_sep_list_edited_is_a_miss() {
        let dir = tempfile::tempdir().unwrap();
        let frame = frame(dir.path());
        let cache = cache(dir.path(), b"model");
        let store = || {
            let stamp = InputStamp::of(&frame).unwrap();
            cache
                .store("A-W4", &frame, &stamp, &prediction(), 1.0)
                .unwrap();
        };
        let changed = Miss::Stale("the entry's map or SEP list differs from what was written");
        store();
        assert!(cache.lookup("A-W4", &frame).is_ok());
        // Another map of the same size (its peak moved), written as a valid .npy.
        let mut other = prediction().map;
        other[[1, 2]] = 0.01;
        other[[2, 3]] = 0.9;
        crate::map_io::write_map(&cache.dir().join("A-W4").join("f1.npy"), &other).unwrap();
        assert_eq!(cache.lookup("A-W4", &frame).unwrap_err(), changed);
        store();
        assert!(cache.lookup("A-W4", &frame).is_ok());
        // The SEP list edited beside its map: one detection moved by 5 px.
        let path = cache.dir().join("A-W4").join("f1.json");
        let mut file = crate::dataset::load_predictions(&path).unwrap();
        file.seps[0].x += 5.0;
        std::fs::write(&path, serde_json::to_vec(&file).unwrap()).unwrap();
        assert_eq!(cache.lookup("A-W4", &frame).unwrap_err(), changed);
        // An entry from before the checksums were written is stale too.
        store();
        let mut file = crate::dataset::load_predictions(&path).unwrap();
        let record = file.extra.get_mut(RECORD_KEY).unwrap();
        record.as_object_mut().unwrap().remove("map_crc32");
        std::fs::write(&path, serde_json::to_vec(&file).unwrap()).unwrap();
        assert_eq!(cache.lookup("A-W4", &frame).unwrap_err(), changed);
    }
}
