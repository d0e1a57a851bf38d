//! Arbitrary bytes and mutated real files through the annotation loader and the LabelMe, COCO and
//! CVAT importers: no panic, an error that names the file, nothing written.
//!
//! `STEMMARK_FUZZ_CASES` sets the cases per property (default 1,000, so 4,000 in all); the
//! README gives the longer run.

#![allow(clippy::unwrap_used, clippy::expect_used)] // Tests may unwrap.

use std::path::Path;

use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
use stemmark::dataset::{Dataset, FrameAnnotation, ImageSize, Plant, save_annotation_file};
use stemmark::geometry::Point;
use stemmark::interop::coco::CocoOrigin;
use stemmark::interop::{
    ImportOptions, InteropFormat, export_dataset, prepare_import_with, read_annotations_with,
};

mod support;
use support::snapshot;

fn cases() -> u32 {
    std::env::var("STEMMARK_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1000)
}

/// A 64×48 dataset of frames 0001 and 0002 with a point, an uncertain point and a polygon each.
fn annotated_dataset(root: &Path) -> Dataset {
    let dataset = support::blank_dataset(root, "fuzz", &["0001", "0002"], 64, 48);
    let seq = &dataset.sequences[0];
    for frame in &seq.frames {
        let mut ann = FrameAnnotation::new(ImageSize {
            width: 64,
            height: 48,
        });
        let mut weed = Plant::point(2, "dicot_weed", Point::new(0.5, 47.5));
        weed.uncertain = true;
        let mut grass = Plant::point(3, "grass_weed", Point::default());
        grass.polygon = Some(vec![[30.0, 10.0], [40.0, 11.0], [35.0, 20.0]]);
        ann.plants = vec![
            Plant::point(1, "sugar_beet", Point::new(10.25, 20.75)),
            weed,
            grass,
        ];
        save_annotation_file(&frame.annotation, &ann, Some(&dataset.meta), None).unwrap();
    }
    Dataset::open(root).unwrap()
}

/// Byte edits applied to a real file: (kind, position, length, byte).
fn mutate(mut bytes: Vec<u8>, edits: &[(u8, usize, usize, u8)]) -> Vec<u8> {
    for &(kind, at, len, byte) in edits {
        if bytes.is_empty() {
            bytes.push(byte);
            continue;
        }
        let at = at % bytes.len();
        let end = (at + len % 16).min(bytes.len());
        match kind % 5 {
            0 => bytes[at] = byte,
            1 => {
                bytes.drain(at..end);
            }
            2 => bytes
                .splice(at..at, std::iter::repeat_n(byte, len % 16 + 1))
                .for_each(drop),
            3 => {
                let copy: Vec<u8> = bytes[at..end].to_vec();
                bytes.splice(at..at, copy).for_each(drop);
            }
            _ => {
                // A digit, quote, bracket or minus where a number or a string was.
                let pick = b"0-9\"[]{},.e<>/;";
                bytes[at] = pick[usize::from(byte) % pick.len()];
            }
        }
    }
    bytes
}

fn input_strategy(seeds: Vec<Vec<u8>>) -> impl Strategy<Value = Vec<u8>> {
    let arbitrary = proptest::collection::vec(any::<u8>(), 0..600);
    let mutated = (
        proptest::sample::select(seeds),
        proptest::collection::vec(
            (any::<u8>(), any::<usize>(), any::<usize>(), any::<u8>()),
            1..8,
        ),
    )
        .prop_map(|(seed, edits)| mutate(seed, &edits));
    prop_oneof![1 => arbitrary, 3 => mutated]
}

/// Where an importer's input goes, relative to the input root.
fn input_name(format: InteropFormat) -> &'static str {
    match format {
        InteropFormat::Labelme => "A-W4/0001.json",
        InteropFormat::Coco => "A-W4.json",
        InteropFormat::Cvat => "A-W4.xml",
    }
}

fn fuzz_importer(format: InteropFormat) {
    let tmp = tempfile::tempdir().unwrap();
    let dataset = annotated_dataset(&tmp.path().join("ds"));
    let exported = tmp.path().join("exported");
    export_dataset(&dataset, format, &exported, CocoOrigin::Centre).unwrap();
    let mut seeds: Vec<Vec<u8>> = snapshot(&exported).into_values().collect();
    let prefix = match format {
        InteropFormat::Labelme => "labelme_",
        InteropFormat::Coco => "coco_",
        InteropFormat::Cvat => "cvat_",
    };
    let corpus = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/bad/export");
    for entry in std::fs::read_dir(&corpus).unwrap() {
        let case = entry.unwrap().path();
        if case
            .file_name()
            .unwrap()
            .to_string_lossy()
            .starts_with(prefix)
        {
            seeds.extend(
                snapshot(&case)
                    .into_iter()
                    .filter(|(p, _)| p.file_name().unwrap() != "expect.txt")
                    .map(|(_, b)| b),
            );
        }
    }
    let before = snapshot(&dataset.root);
    let input_root = tmp.path().join("input");
    let input = input_root.join(input_name(format));
    std::fs::create_dir_all(input.parent().unwrap()).unwrap();
    let lenient = ImportOptions::default();
    let strict = ImportOptions {
        strict: true,
        ..ImportOptions::default()
    };
    let mut runner = TestRunner::new(Config {
        cases: cases(),
        failure_persistence: None,
        ..Config::default()
    });
    runner
        .run(&input_strategy(seeds), |bytes| {
            std::fs::write(&input, &bytes).unwrap();
            for options in [&lenient, &strict] {
                match read_annotations_with(format, &input_root, None, &dataset.meta, options) {
                    Ok(read) => {
                        for note in &read.left_out {
                            prop_assert!(!note.reason.is_empty());
                            prop_assert_eq!(&note.source, &input);
                        }
                        match prepare_import_with(
                            &dataset,
                            &read.meta,
                            read.sequences,
                            &input_root,
                            options,
                        ) {
                            Ok(prepared) => {
                                for note in &prepared.left_out {
                                    prop_assert!(!note.reason.is_empty());
                                }
                            }
                            Err(error) => {
                                let msg = error.to_string();
                                prop_assert!(msg.contains("input"), "{}", msg);
                            }
                        }
                    }
                    Err(error) => {
                        prop_assert!(options.strict);
                        let msg = error.to_string();
                        prop_assert!(msg.contains(input_name(format)), "{}", msg);
                    }
                }
            }
            prop_assert!(snapshot(&dataset.root) == before, "the dataset changed");
            Ok(())
        })
        .unwrap();
}

#[test]
fn labelme_import_survives_arbitrary_and_mutated_files() {
    fuzz_importer(InteropFormat::Labelme);
}

#[test]
fn coco_import_survives_arbitrary_and_mutated_files() {
    fuzz_importer(InteropFormat::Coco);
}

#[test]
fn cvat_import_survives_arbitrary_and_mutated_files() {
    fuzz_importer(InteropFormat::Cvat);
}

#[test]
fn annotation_loader_survives_arbitrary_and_mutated_files() {
    let tmp = tempfile::tempdir().unwrap();
    let dataset = annotated_dataset(&tmp.path().join("ds"));
    let seq = &dataset.sequences[0];
    let frame = &seq.frames[0];
    let seeds = vec![std::fs::read(&frame.annotation).unwrap()];
    let mut others = snapshot(&dataset.root);
    others.remove(&frame.annotation);
    let mut runner = TestRunner::new(Config {
        cases: cases(),
        failure_persistence: None,
        ..Config::default()
    });
    runner
        .run(&input_strategy(seeds), |bytes| {
            std::fs::write(&frame.annotation, &bytes).unwrap();
            if let Err(error) = dataset.load_annotation(seq, frame) {
                let msg = error.to_string();
                prop_assert!(msg.contains("0001.json"), "{}", msg);
            }
            let mut now = snapshot(&dataset.root);
            prop_assert_eq!(now.remove(&frame.annotation), Some(bytes));
            prop_assert!(now == others, "another file changed");
            Ok(())
        })
        .unwrap();
}
