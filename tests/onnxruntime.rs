//! The onnxruntime engine (the `onnxruntime` feature) against tract, the reference, on the
//! built-in model. It needs an onnxruntime library, named by `STEMMARK_TEST_ONNXRUNTIME` (the
//! `libonnxruntime.so` of the PyPI wheel, in `onnxruntime/capi/`); without one the tests say so
//! and pass (under CI they fail). The feature is on by default: `STEMMARK_TEST_ONNXRUNTIME=LIB
//! cargo test --test onnxruntime`.

#![cfg(feature = "onnxruntime")]
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;

use stemmark::network::{ENGINE_TOLERANCE, Network, NetworkError};
use stemmark::synthetic::{SynthConfig, generate_dataset};

/// The library to test against; without one the test passes saying so, except under CI (`CI`
/// set), where the training package's venv holds one and a missing library is a failure.
fn library() -> Option<PathBuf> {
    let lib = std::env::var_os("STEMMARK_TEST_ONNXRUNTIME").map(PathBuf::from);
    if lib.is_none() {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI is set but STEMMARK_TEST_ONNXRUNTIME names no onnxruntime library"
        );
        eprintln!("skipped: STEMMARK_TEST_ONNXRUNTIME names no onnxruntime library");
    }
    lib
}

#[test]
fn onnxruntime_gives_tracts_map_and_seps_on_a_generated_frame() {
    let Some(lib) = library() else { return };
    let dir = tempfile::tempdir().unwrap();
    let config = SynthConfig {
        sequences: vec!["C-W8".into()],
        frames: 1,
        width: 640,
        height: 480,
        fields: Default::default(),
        ..SynthConfig::default()
    };
    generate_dataset(&config, dir.path(), &|_, _| {}).unwrap();
    let dataset = stemmark::dataset::Dataset::open(dir.path()).unwrap();
    let seq = dataset.sequence("C-W8").unwrap();
    let image = stemmark::dataset::load_frame_image(&seq.frames[0]).unwrap();

    let tract = Network::builtin().unwrap();
    let mut onnxruntime = Network::builtin().unwrap();
    onnxruntime.use_onnxruntime(&lib).unwrap();
    assert!(onnxruntime.engine().starts_with("onnxruntime"));
    assert_eq!(tract.engine(), "tract");
    let a = tract.predict_frame(&image).unwrap();
    let b = onnxruntime.predict_frame(&image).unwrap();
    assert_eq!(a.map.dim(), b.map.dim());
    let difference = a
        .map
        .iter()
        .zip(b.map.iter())
        .map(|(x, y)| (x - y).abs())
        .fold(0.0f32, f32::max);
    eprintln!("largest difference of the maps, tract against onnxruntime: {difference:e}");
    assert!(
        difference <= ENGINE_TOLERANCE,
        "max difference {difference}"
    );
    assert!(!a.seps.is_empty());
    assert_eq!(a.seps.len(), b.seps.len());
    for (p, q) in a.seps.iter().zip(&b.seps) {
        assert!(p.position.distance(q.position) < 0.5, "{p:?} {q:?}");
    }

    // Another thread count makes the session again; the output stays the same.
    onnxruntime.set_threads(1).unwrap();
    let c = onnxruntime.predict_frame(&image).unwrap();
    assert_eq!(c.map, b.map);
}

#[test]
fn a_file_that_is_not_onnxruntime_is_refused_naming_it() {
    if library().is_none() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let fake = dir.path().join("libfake_onnxruntime.so");
    std::fs::write(&fake, b"not a shared library").unwrap();
    let mut network = Network::builtin().unwrap();
    for path in [fake.clone(), dir.path().join("missing.so")] {
        let err = network.use_onnxruntime(&path).unwrap_err();
        assert!(matches!(err, NetworkError::OnnxRuntime { .. }), "{err}");
        assert!(
            err.to_string().contains(&path.display().to_string()),
            "{err}"
        );
        // Still on tract, and still running.
        assert_eq!(network.engine(), "tract");
    }
    assert!(
        network
            .infer(&stemmark::export::StackedImage {
                width: 40,
                height: 40,
                pixels: vec![[0.5; 4]; 1600],
            })
            .is_ok()
    );
}
