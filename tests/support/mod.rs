//! Helpers shared by the integration tests that need a dataset of plain images on disk.

#![allow(clippy::unwrap_used, clippy::expect_used)] // Tests may unwrap.
#![allow(dead_code)] // Each test binary uses a part of these.

#[cfg(feature = "gui")]
pub mod gui;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use stemmark::dataset::{
    Dataset, DatasetMeta, SequenceMeta, save_dataset_meta, save_sequence_meta,
};

/// A native dataset named `name` with one sequence `A-W4` of `frames`: black RGB and NIR images
/// of `width`×`height`, no annotations.
pub fn blank_dataset(root: &Path, name: &str, frames: &[&str], width: u32, height: u32) -> Dataset {
    save_dataset_meta(root, &DatasetMeta::new(name)).unwrap();
    let seq = root.join("sequences").join("A-W4");
    let meta = SequenceMeta {
        schema_version: 1,
        id: "A-W4".into(),
        weeks_after_germination: Some(4),
        date: None,
        field: None,
        notes: None,
        extra: Default::default(),
    };
    save_sequence_meta(&seq, &meta).unwrap();
    for dir in ["rgb", "nir"] {
        std::fs::create_dir_all(seq.join(dir)).unwrap();
    }
    for name in frames {
        image::RgbImage::new(width, height)
            .save(seq.join("rgb").join(format!("{name}.png")))
            .unwrap();
        image::GrayImage::new(width, height)
            .save(seq.join("nir").join(format!("{name}.png")))
            .unwrap();
    }
    Dataset::open(root).unwrap()
}

/// Every file under `dir` with its bytes (links read through), to prove that a command changed
/// nothing.
pub fn snapshot(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut files = BTreeMap::new();
    let mut pending = vec![dir.to_owned()];
    while let Some(folder) = pending.pop() {
        for entry in std::fs::read_dir(&folder).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                pending.push(path);
            } else {
                let bytes = std::fs::read(&path).unwrap();
                files.insert(path, bytes);
            }
        }
    }
    files
}
