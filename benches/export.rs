//! Export throughput: the full augmentation (64 samples per 1296×966 frame) in memory, and
//! written to disk as `.npy` with the manifest.
//!
//! The frames come from the synthetic generator (seed 2017, two frames of `A-W4`). With
//! `STEMMARK_BENCH_DATASET=DIR` the dataset is written to DIR and kept, so that
//! `benches/reference_export.py DIR` times the numpy/scipy equivalent on the same frames.

#![allow(clippy::unwrap_used, clippy::expect_used)] // Benches may unwrap.

use std::path::PathBuf;
use std::sync::atomic::AtomicBool;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use rayon::prelude::*;
use stemmark::dataset::{Dataset, load_frame_image};
use stemmark::export::{
    ExportOptions, SplitSpec, downsample_stack, plan, render_sample, run_export, sample_specs,
};
use stemmark::synthetic::{SynthConfig, generate_dataset};

fn dataset_dir() -> (PathBuf, Option<tempfile::TempDir>) {
    if let Some(dir) = std::env::var_os("STEMMARK_BENCH_DATASET") {
        return (PathBuf::from(dir), None);
    }
    let tmp = tempfile::tempdir().unwrap();
    (tmp.path().join("ds"), Some(tmp))
}

fn bench_export(c: &mut Criterion) {
    let (root, _keep) = dataset_dir();
    if !root.join("dataset.json").is_file() {
        let config = SynthConfig {
            sequences: vec!["A-W4".to_owned()],
            frames: 2,
            fields: Default::default(),
            ..SynthConfig::default()
        };
        generate_dataset(&config, &root, &|_, _| {}).unwrap();
    }
    let dataset = Dataset::open(&root).unwrap();
    let spec = SplitSpec::new(Some(vec!["A-W4".to_owned()]), None, None);
    let options = ExportOptions {
        include_unfinished: true,
        ..ExportOptions::default()
    };
    let plan = plan(&dataset, &spec, &options).unwrap();
    let per_frame = plan.samples_per_frame();
    let frames: Vec<_> = plan.frames().map(|(_, f)| f.clone()).collect();
    let params = options.augment.clone();

    let mut group = c.benchmark_group("export");
    group.sample_size(10);
    group.throughput(Throughput::Elements((per_frame * frames.len()) as u64));
    group.bench_function("augment_in_memory_2_frames", |b| {
        b.iter(|| {
            frames.par_iter().for_each(|f| {
                let image = load_frame_image(&f.frame).unwrap();
                let stacked = downsample_stack(&image, params.downsample);
                let seps = f.annotation.certain_seps();
                let size = f.annotation.image;
                for spec in
                    sample_specs(&params, &f.sequence, &f.frame.name, size.width, size.height)
                {
                    std::hint::black_box(render_sample(&stacked, &spec, &seps, &params).unwrap());
                }
            });
        });
    });
    let out_root = tempfile::tempdir().unwrap();
    let mut run = 0;
    group.bench_function("export_to_disk_2_frames", |b| {
        b.iter(|| {
            run += 1;
            let out = out_root.path().join(format!("run{run}"));
            run_export(&plan, &out, &|_, _| {}, &AtomicBool::new(false)).unwrap();
            std::fs::remove_dir_all(&out).unwrap();
        });
    });
    group.finish();
    eprintln!(
        "bytes per sample on disk (npy): {}",
        plan.bytes_per_sample()
    );
}

criterion_group!(benches, bench_export);
criterion_main!(benches);
