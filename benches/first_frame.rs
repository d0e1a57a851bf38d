//! Time to the first frame on a first launch: the demo dataset generated from nothing (its first
//! part: the first sequence's first frames), opened as the workbench opens it, and the frame the
//! workbench lands on decoded. The rest of the demo is generated afterwards in the background and
//! is not part of this figure; the texture upload (milliseconds) is not either.

#![allow(clippy::unwrap_used, clippy::expect_used)] // Benches may unwrap.

use std::time::{Duration, Instant};

use criterion::{Criterion, SamplingMode, criterion_group, criterion_main};
use stemmark::dataset::load_frame_image;
use stemmark::gui::Source;
use stemmark::gui::opening::{Progress, open_dataset};

fn first_frame(c: &mut Criterion) {
    let mut group = c.benchmark_group("first launch");
    // Seconds an iteration: one iteration a sample, ten samples.
    group.sampling_mode(SamplingMode::Flat);
    group.sample_size(10);
    group.warm_up_time(Duration::from_millis(1));
    group.measurement_time(Duration::from_secs(30));
    group.bench_function("cold demo to the first frame decoded", |b| {
        b.iter_custom(|iterations| {
            let mut total = Duration::ZERO;
            for _ in 0..iterations {
                let dir = tempfile::tempdir().expect("a temporary folder");
                let start = Instant::now();
                let doc =
                    open_dataset(&Source::Demo(dir.path().join("demo")), &Progress::default())
                        .expect("the demo opens");
                let (s, f) = doc.first_unfinished();
                let frame = &doc.dataset.sequences[s].frames[f]; // the bench's own demo
                std::hint::black_box(load_frame_image(frame).expect("the frame decodes"));
                total += start.elapsed();
                drop(doc);
            }
            total
        });
    });
    group.finish();
}

criterion_group!(benches, first_frame);
criterion_main!(benches);
