//! Files with one large array (a frame's plants, a frame's detections), read, checked and written
//! item by item.
//!
//! A frame of 170,000 plants is a 23 MB file. Parsed whole into a `serde_json::Value` (each object
//! an ordered map) and checked against the schema, it took about nine times the file's size, and
//! deserializing the frame's own struct is no better: its `#[serde(flatten)]` of unknown keys
//! buffers the whole document in serde's generic content tree first. So a document is taken
//! apart at its top level: every key but the array is a small document of its own, checked and
//! deserialized with the array left empty (which the schema allows), and the array's items are
//! checked one at a time against the item's own schema.
//! - Reading ([`parse_file`]) parses the file as it is read: each item is checked and
//!   deserialized as it comes, so neither the file's bytes nor a tree of it are held.
//! - Writing ([`checked_bytes`]) serializes the document and checks the text item by item.
//!
//! A document this cannot decide (not an object, a key twice, an item that breaks the schema,
//! anything that does not deserialize) goes the whole-document way of [`schema`], so every error
//! reads exactly as it always did; only valid files take the lean way.

use std::marker::PhantomData;
use std::path::Path;
use std::sync::OnceLock;

use jsonschema::Validator;
use serde::de::{DeserializeOwned, DeserializeSeed, MapAccess, SeqAccess, Visitor};
use serde::{Deserialize, Deserializer, Serialize};
use serde_json::value::RawValue;
use serde_json::{Map, Value};

use crate::dataset::error::{DatasetError, Violation, Violations};
use crate::dataset::model::{FrameAnnotation, Plant, Predictions, ScoredSep};
use crate::dataset::schema::{self, FileKind};

/// A file kind whose one array may hold hundreds of thousands of items.
pub trait Document: Serialize + DeserializeOwned {
    const KIND: FileKind;
    /// The array's key at the top level.
    const ARRAY: &'static str;
    /// The name of its items' schema under the file schema's `$defs`.
    const ITEM_DEF: &'static str;
    type Item: DeserializeOwned;
    fn items_mut(&mut self) -> &mut Vec<Self::Item>;
}

impl Document for FrameAnnotation {
    const KIND: FileKind = FileKind::Frame;
    const ARRAY: &'static str = "plants";
    const ITEM_DEF: &'static str = "Plant";
    type Item = Plant;
    fn items_mut(&mut self) -> &mut Vec<Plant> {
        &mut self.plants
    }
}

impl Document for Predictions {
    const KIND: FileKind = FileKind::Predictions;
    const ARRAY: &'static str = "seps";
    const ITEM_DEF: &'static str = "ScoredSep";
    type Item = ScoredSep;
    fn items_mut(&mut self) -> &mut Vec<ScoredSep> {
        &mut self.seps
    }
}

/// Reads the document at `path`: version dispatch, schema check and deserialization exactly as
/// [`schema::parse_file`], in memory near the file's size where the file is valid.
pub fn parse_file<T: Document>(path: &Path) -> Result<T, DatasetError> {
    let file = std::fs::File::open(path).map_err(|source| schema::read_error(path, source))?;
    if let Some(document) = read_lean::<T>(std::io::BufReader::new(file)) {
        return Ok(document);
    }
    // Invalid, or unreadable half-way: read again, whole, for the error the file deserves.
    let bytes = std::fs::read(path).map_err(|source| schema::read_error(path, source))?;
    let value = schema::parse_json(path, &bytes)?;
    drop(bytes);
    schema::parse_value(T::KIND, path, value)
}

/// The bytes `document` is written as (pretty JSON and a trailing newline), checked against the
/// schema first exactly as [`schema::to_checked_value`] checks it: an invalid document is refused
/// with the same violations.
pub fn checked_bytes<T: Document>(path: &Path, document: &T) -> Result<Vec<u8>, DatasetError> {
    if let Ok(mut bytes) = serde_json::to_vec_pretty(document)
        && lean_parts::<T, _>(serde_json::Deserializer::from_slice(&bytes), false).is_some()
    {
        bytes.push(b'\n');
        return Ok(bytes);
    }
    let value = schema::to_checked_value(T::KIND, path, document)?;
    let mut bytes = serde_json::to_vec_pretty(&value).map_err(|e| DatasetError::Invalid {
        path: path.to_owned(),
        violations: Violations(vec![Violation::new("", e.to_string())]),
    })?;
    bytes.push(b'\n');
    Ok(bytes)
}

/// The document `reader` holds, where it is valid; `None` where the lean way cannot tell (see the
/// module docs). The text is parsed as it is read: the array's items are checked and
/// deserialized one by one, and neither the file's bytes nor its array are ever whole in
/// memory beside the result.
fn read_lean<T: Document>(reader: impl std::io::Read) -> Option<T> {
    let deserializer = serde_json::Deserializer::from_reader(reader);
    let (shell, items) = lean_parts::<T, _>(deserializer, true)?;
    let mut document: T = serde_json::from_value(Value::Object(shell)).ok()?;
    *document.items_mut() = items;
    Some(document)
}

/// A document's top level (its array left empty) and the array's items, deserialized where
/// `keep` and otherwise only checked, where the whole text meets the schema; `None` otherwise.
fn lean_parts<'de, T: Document, R: serde_json::de::Read<'de>>(
    mut deserializer: serde_json::Deserializer<R>,
    keep: bool,
) -> Option<LeanParts<T>> {
    let (shell, items) = Lean::<T> {
        keep,
        document: PhantomData,
    }
    .deserialize(&mut deserializer)
    .ok()?;
    deserializer.end().ok()?;
    let shell = Value::Object(shell);
    if !schema::validator(T::KIND).ok()?.is_valid(&shell) {
        return None;
    }
    match shell {
        Value::Object(shell) => Some((shell, items)),
        _ => None,
    }
}

/// Reads a document's top level: every key but the array as a value (the array's place kept,
/// empty), the array's items checked against their schema as they come, and deserialized where
/// `keep`. Any item that breaks its schema, or a key given twice, is an error (the caller then
/// reads the whole document for the message).
struct Lean<T> {
    keep: bool,
    document: PhantomData<T>,
}

type LeanParts<T> = (Map<String, Value>, Vec<<T as Document>::Item>);

impl<'de, T: Document> DeserializeSeed<'de> for Lean<T> {
    type Value = LeanParts<T>;

    fn deserialize<D: Deserializer<'de>>(self, deserializer: D) -> Result<Self::Value, D::Error> {
        deserializer.deserialize_map(self)
    }
}

impl<'de, T: Document> Visitor<'de> for Lean<T> {
    type Value = LeanParts<T>;

    fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("a JSON object")
    }

    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Self::Value, A::Error> {
        let mut shell = Map::new();
        let mut items = Vec::new();
        while let Some(key) = map.next_key::<String>()? {
            let value = if key == T::ARRAY {
                items = map.next_value_seed(Items::<T> {
                    keep: self.keep,
                    document: PhantomData,
                })?;
                Value::Array(Vec::new())
            } else {
                map.next_value::<Value>()?
            };
            if shell.insert(key, value).is_some() {
                return Err(serde::de::Error::custom("a key twice"));
            }
        }
        Ok((shell, items))
    }
}

/// The array of a [`Lean`] read: each item checked, and deserialized where `keep`, as it is
/// parsed.
struct Items<T> {
    keep: bool,
    document: PhantomData<T>,
}

impl<'de, T: Document> DeserializeSeed<'de> for Items<T> {
    type Value = Vec<T::Item>;

    fn deserialize<D: Deserializer<'de>>(self, deserializer: D) -> Result<Self::Value, D::Error> {
        deserializer.deserialize_seq(self)
    }
}

impl<'de, T: Document> Visitor<'de> for Items<T> {
    type Value = Vec<T::Item>;

    fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("an array")
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
        let invalid = || serde::de::Error::custom("an item breaks its schema");
        let validator = item_validator(T::KIND, T::ITEM_DEF).ok_or_else(invalid)?;
        let mut items = Vec::new();
        while let Some(value) = seq.next_element::<Value>()? {
            if !validator.is_valid(&value) {
                return Err(invalid());
            }
            if self.keep {
                items.push(serde_json::from_value(value).map_err(|_| invalid())?);
            }
        }
        Ok(items)
    }
}

/// The validator of `def` under the committed schema of `kind`, compiled once per kind: the file
/// schema's `$defs` with a root that refers to `def`.
fn item_validator(kind: FileKind, def: &str) -> Option<&'static Validator> {
    static FRAME: OnceLock<Option<Validator>> = OnceLock::new();
    static PREDICTIONS: OnceLock<Option<Validator>> = OnceLock::new();
    let cell = match kind {
        FileKind::Frame => &FRAME,
        FileKind::Predictions => &PREDICTIONS,
        FileKind::Dataset | FileKind::Sequence => return None,
    };
    cell.get_or_init(|| {
        let file: Value = serde_json::from_str(schema::committed(kind)).ok()?;
        let mut root = Map::new();
        for key in ["$schema", "$defs"] {
            root.insert(key.to_owned(), file.get(key)?.clone());
        }
        root.insert("$ref".to_owned(), Value::from(format!("#/$defs/{def}")));
        jsonschema::draft202012::options()
            .build(&Value::Object(root))
            .ok()
    })
    .as_ref()
}

/// The keys of an object as values, and one array's items as raw text (see [`split_object`]).
pub(crate) type Split<'a> = (Map<String, Value>, Option<Vec<&'a RawValue>>);

/// A JSON object's top level, with the array at `key` as raw items (an import's shapes or
/// annotations, parsed one at a time by the reader): the other keys as values, and the items, or
/// `None` where `key` is missing or not an array (it then stays among the other keys). A key
/// given twice counts as its last, as in a parse of the whole. `None` for a text that is not a
/// JSON object, which the caller parses whole for its error.
pub(crate) fn split_object<'a>(text: &'a str, key: &str) -> Option<Split<'a>> {
    let Entries(entries) = serde_json::from_str(text).ok()?;
    let mut others = Map::with_capacity(entries.len());
    let mut items = None;
    for (name, raw) in entries {
        if name == key
            && let Ok(list) = serde_json::from_str::<Vec<&RawValue>>(raw.get())
        {
            others.shift_remove(&name);
            items = Some(list);
        } else {
            if name == key {
                items = None;
            }
            others.insert(name, serde_json::from_str(raw.get()).ok()?);
        }
    }
    Some((others, items))
}

/// A JSON object's entries in their order, each value as raw text borrowed from the input.
/// (serde_json's maps cannot hold raw values, and a struct cannot list unknown keys in order.)
struct Entries<'de>(Vec<(String, &'de RawValue)>);

impl<'de> Deserialize<'de> for Entries<'de> {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct EntriesVisitor<'de>(PhantomData<&'de ()>);
        impl<'de> Visitor<'de> for EntriesVisitor<'de> {
            type Value = Entries<'de>;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("a JSON object")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Entries<'de>, A::Error> {
                let mut entries = Vec::new();
                while let Some(entry) = map.next_entry::<String, &'de RawValue>()? {
                    entries.push(entry);
                }
                Ok(Entries(entries))
            }
        }
        deserializer.deserialize_map(EntriesVisitor(PhantomData))
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use crate::dataset::model::ImageSize;
    use crate::geometry::Point;

    /// The lean way is exact only while the schema constrains the array by its items alone.
    #[test]
    fn the_large_arrays_are_constrained_by_their_items_alone() {
        fn keys(kind: FileKind, array: &str) -> Vec<String> {
            let file: Value = serde_json::from_str(schema::committed(kind)).unwrap();
            let mut keys: Vec<String> = file["properties"][array]
                .as_object()
                .unwrap()
                .keys()
                .cloned()
                .collect();
            keys.sort();
            keys
        }
        let allowed = ["default", "description", "items", "type"];
        for key in keys(FileKind::Frame, FrameAnnotation::ARRAY) {
            assert!(allowed.contains(&key.as_str()), "plants: {key}");
        }
        for key in keys(FileKind::Predictions, Predictions::ARRAY) {
            assert!(allowed.contains(&key.as_str()), "seps: {key}");
        }
    }

    fn frame() -> FrameAnnotation {
        let mut ann = FrameAnnotation::new(ImageSize {
            width: 100,
            height: 80,
        });
        ann.plants = (1..=3)
            .map(|i| Plant::point(i, "sugar_beet", Point::new(i as f64 * 10.0, 5.5)))
            .collect();
        ann.plants[1].note = Some("leaf".into());
        ann.plants[2].extra.insert("by".into(), Value::from("tool"));
        ann.extra.insert("camera_id".into(), Value::from(7));
        ann
    }

    #[test]
    fn lean_reading_and_writing_equal_the_whole_document_way() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f.json");
        let ann = frame();
        let bytes = checked_bytes(&path, &ann).unwrap();
        let value = schema::to_checked_value(FileKind::Frame, &path, &ann).unwrap();
        let mut whole = serde_json::to_vec_pretty(&value).unwrap();
        whole.push(b'\n');
        assert_eq!(
            String::from_utf8(bytes.clone()).unwrap(),
            String::from_utf8(whole).unwrap()
        );
        // The unknown keys come back in their places.
        assert_eq!(read_lean::<FrameAnnotation>(&bytes[..]), Some(ann.clone()));
        std::fs::write(&path, &bytes).unwrap();
        assert_eq!(parse_file::<FrameAnnotation>(&path).unwrap(), ann);
    }

    #[test]
    fn what_the_lean_way_cannot_decide_gets_the_whole_document_errors() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f.json");
        let cases = [
            // An item breaking its schema.
            r#"{"schema_version": 1, "image": {"width": 4, "height": 4},
                "plants": [{"id": 1, "class": "a", "sep": [1, "abc"]}]}"#,
            // The array not an array.
            r#"{"schema_version": 1, "image": {"width": 4, "height": 4}, "plants": 3}"#,
            // A newer version.
            r#"{"schema_version": 2, "image": {"width": 4, "height": 4}}"#,
            // A key twice.
            r#"{"schema_version": 1, "image": {"width": 4, "height": 4}, "plants": [],
                "plants": [{"id": 1}]}"#,
            // Not an object.
            "[1, 2]",
        ];
        for text in cases {
            assert!(
                read_lean::<FrameAnnotation>(text.as_bytes()).is_none(),
                "{text}"
            );
            std::fs::write(&path, text).unwrap();
            let lean = parse_file::<FrameAnnotation>(&path).map_err(|e| e.to_string());
            let whole = schema::parse_file::<FrameAnnotation>(FileKind::Frame, &path)
                .map_err(|e| e.to_string());
            assert_eq!(lean, whole, "{text}");
        }
    }

    #[test]
    fn a_document_that_breaks_the_schema_is_refused_with_the_whole_document_violations() {
        let path = Path::new("f.json");
        let mut ann = frame();
        ann.plants[0].sep[0] = f64::NAN;
        let lean = checked_bytes(path, &ann).map_err(|e| e.to_string());
        let whole = schema::to_checked_value(FileKind::Frame, path, &ann)
            .map(|_| Vec::new())
            .map_err(|e| e.to_string());
        assert!(lean.is_err(), "{lean:?}");
        assert_eq!(lean, whole);
    }
}
