//! The committed JSON Schema files match the Rust types; the example files of every schema
//! version validate and load.
//!
//! Regenerate `dataset_schema/v<current>/*.schema.json` after changing the types with
//! `STEMMARK_REGENERATE=1 cargo test --test schema`.

#![allow(clippy::unwrap_used, clippy::expect_used)] // Tests may unwrap.

use std::path::{Path, PathBuf};

use stemmark::dataset::schema::{self, FileKind};
use stemmark::dataset::{
    DatasetError, DatasetMeta, FrameAnnotation, FrameStatus, GeometryKind, Predictions,
    SCHEMA_VERSION, SequenceMeta,
};

fn schema_dir(version: u32) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("dataset_schema")
        .join(format!("v{version}"))
}

fn pretty(value: &serde_json::Value) -> String {
    let mut text = serde_json::to_string_pretty(value).unwrap();
    text.push('\n');
    text
}

#[test]
fn committed_schemas_match_the_types() {
    let regenerate = std::env::var_os("STEMMARK_REGENERATE").is_some_and(|v| v == "1");
    let dir = schema_dir(SCHEMA_VERSION);
    let mut stale = Vec::new();
    for kind in FileKind::ALL {
        let path = dir.join(kind.schema_file_name());
        let generated = pretty(&schema::generate(kind));
        let committed = std::fs::read_to_string(&path).unwrap_or_default();
        if generated != committed {
            if regenerate {
                std::fs::write(&path, &generated).unwrap();
            } else {
                stale.push(path.display().to_string());
            }
        }
    }
    assert!(
        stale.is_empty(),
        "schema files differ from the types (run with STEMMARK_REGENERATE=1, then rebuild): {stale:?}"
    );
    if regenerate {
        // The binary still holds the old copies; the next (normal) run checks them.
        return;
    }
    // What the binary compiled in is what is on disk.
    for kind in FileKind::ALL {
        let on_disk = std::fs::read_to_string(dir.join(kind.schema_file_name())).unwrap();
        assert_eq!(
            schema::committed(kind),
            on_disk,
            "{kind:?}: rebuild after regenerating"
        );
    }
}

#[test]
fn schemas_are_valid_draft_2020_12_with_the_version_const() {
    for kind in FileKind::ALL {
        let value: serde_json::Value = serde_json::from_str(schema::committed(kind)).unwrap();
        assert_eq!(
            value["$schema"], "https://json-schema.org/draft/2020-12/schema",
            "{kind:?}"
        );
        jsonschema::meta::validate(&value).unwrap();
        assert_eq!(
            value["properties"]["schema_version"]["const"], 1,
            "{kind:?}"
        );
        let required = value["required"].as_array().unwrap();
        assert!(required.contains(&"schema_version".into()), "{kind:?}");
    }
    let frame: serde_json::Value =
        serde_json::from_str(schema::committed(FileKind::Frame)).unwrap();
    let plant = &frame["$defs"]["Plant"];
    assert_eq!(plant["properties"]["polygon"]["minItems"], 3);
    assert_eq!(
        frame["$defs"]["FrameStatus"]["enum"]
            .as_array()
            .unwrap()
            .len(),
        4
    );
    // Unknown keys are allowed (and kept by the loaders).
    assert_eq!(plant["additionalProperties"], true);
}

fn kind_of_example(path: &Path) -> FileKind {
    let name = path.file_name().unwrap().to_str().unwrap();
    FileKind::ALL
        .into_iter()
        .find(|k| name.starts_with(k.stem()))
        .unwrap_or_else(|| panic!("example {name} does not start with a file kind"))
}

fn examples(version: u32) -> Vec<PathBuf> {
    let mut paths: Vec<PathBuf> = std::fs::read_dir(schema_dir(version).join("examples"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .collect();
    paths.sort();
    paths
}

#[test]
fn every_example_validates_and_loads() {
    let paths = examples(SCHEMA_VERSION);
    assert!(paths.len() >= 4);
    for path in paths {
        let kind = kind_of_example(&path);
        let value = schema::read_json(&path).unwrap();
        let violations = schema::check(kind, &value).unwrap();
        assert!(violations.is_empty(), "{}: {violations:?}", path.display());
        match kind {
            FileKind::Dataset => drop(schema::parse_file::<DatasetMeta>(kind, &path).unwrap()),
            FileKind::Sequence => drop(schema::parse_file::<SequenceMeta>(kind, &path).unwrap()),
            FileKind::Frame => drop(schema::parse_file::<FrameAnnotation>(kind, &path).unwrap()),
            FileKind::Predictions => {
                drop(stemmark::dataset::load_predictions(&path).unwrap());
            }
        }
    }
}

/// Fixture of schema version 1: these files must keep loading, with these values, in every
/// later build (a later version migrates them on load).
#[test]
fn v1_examples_keep_loading() {
    let dir = schema_dir(1).join("examples");
    let meta: DatasetMeta =
        schema::parse_file(FileKind::Dataset, &dir.join("dataset.json")).unwrap();
    assert_eq!(meta.classes.len(), 3);
    assert_eq!(
        meta.class("grass_weed").unwrap().geometry,
        GeometryKind::Polygon
    );
    assert_eq!(meta.gsd_mm_per_px, Some(0.3));
    assert_eq!(meta.default_sigma_px, 17.0);
    assert!(meta.extra.contains_key("x_lab_notes"));

    let seq: SequenceMeta =
        schema::parse_file(FileKind::Sequence, &dir.join("sequence.json")).unwrap();
    assert_eq!(seq.id, "A-W4");
    assert_eq!(seq.weeks_after_germination, Some(4));

    let frame: FrameAnnotation =
        schema::parse_file(FileKind::Frame, &dir.join("frame.json")).unwrap();
    assert_eq!(frame.status, FrameStatus::Done);
    assert_eq!((frame.image.width, frame.image.height), (1296, 966));
    assert_eq!(frame.plants.len(), 3);
    assert!(frame.plants[1].uncertain);
    assert_eq!(frame.plants[2].polygon.as_ref().unwrap().len(), 4);

    let empty: FrameAnnotation =
        schema::parse_file(FileKind::Frame, &dir.join("frame_unlabelled.json")).unwrap();
    assert_eq!(empty.status, FrameStatus::Unlabelled);
    assert!(empty.plants.is_empty());

    let predictions: Predictions =
        stemmark::dataset::load_predictions(&dir.join("predictions.json")).unwrap();
    assert_eq!(predictions.seps.len(), 2);
    assert_eq!(predictions.downsample, 2.0);
}

#[test]
fn newer_version_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("0001.json");
    std::fs::write(
        &path,
        r#"{"schema_version": 7, "image": {"width": 8, "height": 6}, "whatever": []}"#,
    )
    .unwrap();
    let error = schema::parse_file::<FrameAnnotation>(FileKind::Frame, &path).unwrap_err();
    assert!(matches!(
        error,
        DatasetError::NewerSchemaVersion { found: 7, .. }
    ));
    let message = error.to_string();
    assert!(
        message.contains("schema version 7 is newer than this build supports (1)"),
        "{message}"
    );
    assert!(message.ends_with(&path.display().to_string()), "{message}");
}

#[test]
fn schema_errors_name_pointer_rule_and_file() {
    let dir = tempfile::tempdir().unwrap();
    let annotations = dir.path().join("annotations");
    std::fs::create_dir(&annotations).unwrap();
    let path = annotations.join("0001.json");
    std::fs::write(
        &path,
        r#"{"schema_version": 1, "image": {"width": 8, "height": 6}, "status": "finished",
            "plants": [{"id": 1, "class": "sugar_beet", "sep": [1, 2]},
                       {"id": 2, "class": "sugar_beet", "sep": [1, 2]},
                       {"id": 3, "class": "sugar_beet", "sep": ["abc", 2]}]}"#,
    )
    .unwrap();
    let error = schema::parse_file::<FrameAnnotation>(FileKind::Frame, &path).unwrap_err();
    let message = error.to_string();
    assert!(
        message.contains(r#"/plants/2/sep/0: "abc" is not of type "number" (type)"#),
        "{message}"
    );
    assert!(message.contains("/status: "), "{message}");
    assert!(message.contains("(enum)"), "{message}");
    assert!(
        message.ends_with(&format!(" in {}", path.display())),
        "{message}"
    );
    assert_eq!(error.violations().len(), 2);
}

#[test]
fn truncated_json_gives_line_and_column() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("0001.json");
    std::fs::write(&path, "{\n  \"schema_version\": 1,\n  \"image\": {\"wid").unwrap();
    let error = schema::parse_file::<FrameAnnotation>(FileKind::Frame, &path).unwrap_err();
    let DatasetError::Json { line, .. } = &error else {
        panic!("{error:?}");
    };
    assert_eq!(*line, 3);
    let message = error.to_string();
    assert!(message.contains("line 3, column"), "{message}");
    assert!(message.contains("truncated"), "{message}");
    assert!(message.ends_with(&path.display().to_string()), "{message}");
}
