//! JSON Schema of the dataset files: generation from the Rust types, validation, version dispatch.
//!
//! # Versions and migration
//!
//! Every file carries `schema_version`. The schema of each released version is committed under
//! `dataset_schema/v<N>/` and compiled into the binary from there, so a file is always checked
//! against the contract of the version it declares. [`parse_file`] dispatches on the version:
//!
//! - `1` (this build's [`SCHEMA_VERSION`]): checked against `dataset_schema/v1/`, deserialized.
//! - newer than this build: refused with "schema version N is newer than this build supports (1)".
//! - `0`: refused (versions start at 1).
//! - missing or not an integer: checked against the current schema, which reports the problem.
//!
//! When version 2 comes, `dataset_schema/v1/` stays as it is, the types describe v2 and generate
//! `dataset_schema/v2/`, and the dispatch gains one arm: a v1 file is checked against the v1
//! schema, rewritten into v2 form by a `migrate_v1_to_v2(Value) -> Value` step, then checked and
//! deserialized as v2. Files are rewritten as v2 only when saved. The v1 example files keep
//! loading forever (a fixture test holds that).

use std::path::Path;
use std::sync::OnceLock;

use jsonschema::error::ValidationErrorKind;
use jsonschema::{ValidationError, Validator};
use schemars::JsonSchema;
use serde::de::DeserializeOwned;
use serde_json::Value;

use crate::dataset::error::{DatasetError, Violation, Violations};
use crate::dataset::model::{
    DatasetMeta, FrameAnnotation, Predictions, SCHEMA_VERSION, SequenceMeta,
};

/// The kinds of JSON file in a dataset, one schema each.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum FileKind {
    /// `dataset.json`
    Dataset,
    /// `sequences/<seq>/sequence.json`
    Sequence,
    /// `sequences/<seq>/annotations/<frame>.json`
    Frame,
    /// A predictions file: the detections of one frame.
    Predictions,
}

impl FileKind {
    pub const ALL: [FileKind; 4] = [
        FileKind::Dataset,
        FileKind::Sequence,
        FileKind::Frame,
        FileKind::Predictions,
    ];

    /// The stem of the schema's file name: `dataset_schema/v1/<stem>.schema.json`.
    pub fn stem(self) -> &'static str {
        match self {
            FileKind::Dataset => "dataset",
            FileKind::Sequence => "sequence",
            FileKind::Frame => "frame",
            FileKind::Predictions => "predictions",
        }
    }

    /// `<stem>.schema.json`
    pub fn schema_file_name(self) -> String {
        format!("{}.schema.json", self.stem())
    }

    fn title(self) -> &'static str {
        match self {
            FileKind::Dataset => "stemmark dataset (dataset.json)",
            FileKind::Sequence => "stemmark sequence (sequence.json)",
            FileKind::Frame => "stemmark frame annotation (annotations/<frame>.json)",
            FileKind::Predictions => "stemmark predictions (the detected SEPs of one frame)",
        }
    }
}

/// Generates the current version's schema of `kind` from the Rust types (draft 2020-12).
///
/// This is what `dataset_schema/v1/` must hold; a test compares them and rewrites the files when
/// run with `STEMMARK_REGENERATE=1`.
pub fn generate(kind: FileKind) -> Value {
    let schema = match kind {
        FileKind::Dataset => root_schema::<DatasetMeta>(),
        FileKind::Sequence => root_schema::<SequenceMeta>(),
        FileKind::Frame => root_schema::<FrameAnnotation>(),
        FileKind::Predictions => root_schema::<Predictions>(),
    };
    // Head the document with `$schema` and `title`, then the generated keys in their order.
    let mut head = serde_json::Map::new();
    let body = match schema.to_value() {
        Value::Object(body) => body,
        other => return other,
    };
    if let Some(meta) = body.get("$schema") {
        head.insert("$schema".into(), meta.clone());
    }
    head.insert("title".into(), Value::from(kind.title()));
    for (key, value) in body {
        if key != "$schema" && key != "title" {
            head.insert(key, value);
        }
    }
    Value::Object(head)
}

fn root_schema<T: JsonSchema>() -> schemars::Schema {
    schemars::generate::SchemaSettings::draft2020_12()
        .into_generator()
        .into_root_schema_for::<T>()
}

/// The committed schema text of `kind` for the current version, as compiled into this build.
pub fn committed(kind: FileKind) -> &'static str {
    match kind {
        FileKind::Dataset => include_str!("../../dataset_schema/v1/dataset.schema.json"),
        FileKind::Sequence => include_str!("../../dataset_schema/v1/sequence.schema.json"),
        FileKind::Frame => include_str!("../../dataset_schema/v1/frame.schema.json"),
        FileKind::Predictions => include_str!("../../dataset_schema/v1/predictions.schema.json"),
    }
}

type Compiled = Result<Validator, String>;

/// The v1 validator of `kind`, compiled once.
pub(crate) fn validator(kind: FileKind) -> Result<&'static Validator, DatasetError> {
    static DATASET: OnceLock<Compiled> = OnceLock::new();
    static SEQUENCE: OnceLock<Compiled> = OnceLock::new();
    static FRAME: OnceLock<Compiled> = OnceLock::new();
    static PREDICTIONS: OnceLock<Compiled> = OnceLock::new();
    let cell = match kind {
        FileKind::Dataset => &DATASET,
        FileKind::Sequence => &SEQUENCE,
        FileKind::Frame => &FRAME,
        FileKind::Predictions => &PREDICTIONS,
    };
    let compiled = cell.get_or_init(|| {
        let schema: Value = serde_json::from_str(committed(kind)).map_err(|e| e.to_string())?;
        jsonschema::draft202012::options()
            .build(&schema)
            .map_err(|e| e.to_string())
    });
    compiled
        .as_ref()
        .map_err(|message| DatasetError::SchemaUnavailable {
            what: kind.stem(),
            message: message.clone(),
        })
}

/// Checks `value` against the committed v1 schema of `kind` and lists every violation, each with
/// its JSON pointer and the keyword broken: `/plants/2/sep/0: "abc" is not of type "number" (type)`.
///
/// An optional field's schema is `anyOf: [<its type>, null]`; where such a field is present but
/// wrong, the violations of its own type are listed (`/camera/height_m: 0.0 is less than or equal
/// to the minimum of 0`) instead of one "not valid under any of the schemas" at the field.
pub fn check(kind: FileKind, value: &Value) -> Result<Vec<Violation>, DatasetError> {
    let validator = validator(kind)?;
    let mut violations = Vec::new();
    for error in validator.iter_errors(value) {
        push_violations(&error, &mut violations);
    }
    Ok(violations)
}

/// The violations `error` stands for: those of the one branch that applies where `error` is an
/// optional field's `anyOf` (see [`check`]), else the error itself.
fn push_violations(error: &ValidationError<'_>, out: &mut Vec<Violation>) {
    if let Some(errors) = optional_field_errors(error) {
        for inner in errors {
            push_violations(inner, out);
        }
        return;
    }
    let pointer = error.instance_path().to_string();
    let keyword = error.kind().keyword();
    let mut message = match error.kind() {
        // The crate's own message names only the first few options.
        ValidationErrorKind::Enum { options } => {
            let listed = options.as_array().map(|o| {
                o.iter()
                    .map(Value::to_string)
                    .collect::<Vec<_>>()
                    .join(", ")
            });
            format!(
                "{} is not one of {} ({keyword})",
                error.instance(),
                listed.unwrap_or_else(|| options.to_string())
            )
        }
        _ => format!("{error} ({keyword})"),
    };
    if let Some(hint) = non_finite_hint(error.instance()) {
        message.push_str(hint);
    }
    if keyword == "minItems" && pointer.ends_with("/polygon") {
        message.push_str(": a polygon needs at least 3 vertices");
    }
    out.push(Violation::new(pointer, message));
}

/// Where `error` is an `anyOf` over a value that is not null and every branch but one failed
/// only on its type (the `null` branch of an optional field), that one branch's errors.
fn optional_field_errors<'e>(
    error: &'e ValidationError<'_>,
) -> Option<&'e [ValidationError<'static>]> {
    let ValidationErrorKind::AnyOf { context } = error.kind() else {
        return None;
    };
    if error.instance().is_null() {
        return None;
    }
    let at = error.instance_path();
    let type_only = |branch: &[ValidationError<'static>]| {
        !branch.is_empty()
            && branch
                .iter()
                .all(|e| e.kind().keyword() == "type" && e.instance_path() == at)
    };
    let mut others = context.iter().filter(|branch| !type_only(branch));
    match (others.next(), others.next()) {
        (Some(branch), None) if !branch.is_empty() && context.len() > 1 => Some(branch),
        _ => None,
    }
}

/// JSON has no NaN or infinity; files written by other tools sometimes spell them as strings.
fn non_finite_hint(instance: &Value) -> Option<&'static str> {
    let text = instance.as_str()?.trim().trim_start_matches(['+', '-']);
    let lower = text.to_ascii_lowercase();
    matches!(lower.as_str(), "nan" | "inf" | "infinity")
        .then_some(": coordinates must be finite numbers, JSON has no NaN or infinity")
}

/// Reads a file as JSON. Syntax errors (a truncated file, a number too large for a 64-bit float)
/// give the line and column.
pub fn read_json(path: &Path) -> Result<Value, DatasetError> {
    let bytes = std::fs::read(path).map_err(|source| read_error(path, source))?;
    parse_json(path, &bytes)
}

pub(crate) fn read_error(path: &Path, source: std::io::Error) -> DatasetError {
    if source.kind() == std::io::ErrorKind::NotFound {
        DatasetError::Missing {
            what: "file",
            path: path.to_owned(),
        }
    } else {
        DatasetError::Read {
            path: path.to_owned(),
            source,
        }
    }
}

/// Parses JSON bytes; see [`read_json`].
pub fn parse_json(path: &Path, bytes: &[u8]) -> Result<Value, DatasetError> {
    serde_json::from_slice(bytes).map_err(|e| json_error(path, &e))
}

fn json_error(path: &Path, e: &serde_json::Error) -> DatasetError {
    let full = e.to_string();
    let suffix = format!(" at line {} column {}", e.line(), e.column());
    let mut message = full.strip_suffix(&suffix).unwrap_or(&full).to_owned();
    if e.is_eof() {
        message.push_str(" (the file ends early: truncated?)");
    } else if message.contains("number out of range") {
        message.push_str(" (not a finite 64-bit number: coordinates must be finite)");
    }
    DatasetError::Json {
        path: path.to_owned(),
        line: e.line(),
        column: e.column(),
        message,
    }
}

/// The `schema_version` a document declares, if it is a non-negative integer.
pub fn declared_version(value: &Value) -> Option<u64> {
    value.get("schema_version")?.as_u64()
}

/// Version dispatch, schema check and deserialization of one parsed file (see the module docs).
pub fn parse_value<T: DeserializeOwned>(
    kind: FileKind,
    path: &Path,
    value: Value,
) -> Result<T, DatasetError> {
    match declared_version(&value) {
        Some(found) if found > u64::from(SCHEMA_VERSION) => {
            return Err(DatasetError::NewerSchemaVersion {
                path: path.to_owned(),
                found,
            });
        }
        Some(0) => {
            return Err(DatasetError::UnsupportedSchemaVersion {
                path: path.to_owned(),
                found: 0,
            });
        }
        // Version 1, or no usable version: the v1 schema reports what is wrong.
        _ => {}
    }
    let violations = check(kind, &value)?;
    if !violations.is_empty() {
        return Err(DatasetError::Schema {
            path: path.to_owned(),
            violations: Violations(violations),
        });
    }
    serde_json::from_value(value).map_err(|e| DatasetError::Invalid {
        path: path.to_owned(),
        violations: Violations(vec![Violation::new("", e.to_string())]),
    })
}

/// Reads, checks and deserializes one file of `kind`.
pub fn parse_file<T: DeserializeOwned>(kind: FileKind, path: &Path) -> Result<T, DatasetError> {
    let value = read_json(path)?;
    parse_value(kind, path, value)
}

/// Serializes `value` and checks it against the schema of `kind`, so that nothing invalid is
/// ever written. Non-finite floats (which serde_json would write as `null`) are refused here.
pub fn to_checked_value<T: serde::Serialize>(
    kind: FileKind,
    path: &Path,
    value: &T,
) -> Result<Value, DatasetError> {
    let json = serde_json::to_value(value).map_err(|e| DatasetError::Invalid {
        path: path.to_owned(),
        violations: Violations(vec![Violation::new("", e.to_string())]),
    })?;
    let violations = check(kind, &json)?;
    if violations.is_empty() {
        Ok(json)
    } else {
        Err(DatasetError::Invalid {
            path: path.to_owned(),
            violations: Violations(violations),
        })
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    fn dataset_with_camera(camera: Value) -> Value {
        let mut value = serde_json::to_value(DatasetMeta::new("d")).unwrap();
        value["camera"] = camera;
        value
    }

    #[test]
    fn a_wrong_optional_block_names_its_field() {
        let value = dataset_with_camera(serde_json::json!(
            {"height_m": 0.0, "fx_px": 3000.0, "fy_px": 3000.0, "cx_px": 4.0, "cy_px": 3.0}
        ));
        let violations = check(FileKind::Dataset, &value).unwrap();
        assert_eq!(violations.len(), 1, "{violations:?}");
        assert_eq!(violations[0].pointer, "/camera/height_m");
        assert!(
            violations[0].message.contains("exclusiveMinimum"),
            "{violations:?}"
        );
        // A missing field and a wrong type: each listed at its own place.
        let value = dataset_with_camera(serde_json::json!(
            {"height_m": "high", "fx_px": 3000.0, "fy_px": 3000.0, "cx_px": 4.0}
        ));
        let mut pointers: Vec<String> = check(FileKind::Dataset, &value)
            .unwrap()
            .into_iter()
            .map(|v| v.pointer)
            .collect();
        pointers.sort();
        assert_eq!(pointers, ["/camera", "/camera/height_m"]);
    }

    #[test]
    fn an_optional_block_may_be_null_but_not_another_type() {
        let value = dataset_with_camera(Value::Null);
        assert!(check(FileKind::Dataset, &value).unwrap().is_empty());
        // A number fails both branches on their type: the anyOf itself is reported.
        let value = dataset_with_camera(serde_json::json!(3));
        let violations = check(FileKind::Dataset, &value).unwrap();
        assert_eq!(violations.len(), 1, "{violations:?}");
        assert_eq!(violations[0].pointer, "/camera");
    }
}
