//! Landmark maps on disk: `map.json` (versioned), `map.csv` and `map.geojson`; reading a map from
//! its JSON file, its folder, or a CSV file with `x_m` and `y_m` columns (the generator's
//! `landmarks_true.csv`, or a `map.csv`).

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::Serialize;
use serde_json::Value;

use super::map::{
    CoordinateFrame, Landmark, LandmarkMap, MAP_FORMAT, MAP_SCHEMA_VERSION, MapSource,
};
use crate::dataset::io::{write_atomic_streamed, write_json_atomic};

pub const MAP_JSON: &str = "map.json";
pub const MAP_CSV: &str = "map.csv";
pub const MAP_GEOJSON: &str = "map.geojson";

/// The JSON Schema (draft 2020-12) of `map.json` version 1, generated from [`LandmarkMap`]; the
/// committed copy is `dataset_schema/v1/map.schema.json`.
pub fn map_schema() -> Value {
    schema_for::<LandmarkMap>("stemmark landmark map (map.json)")
}

/// The JSON Schema (draft 2020-12) of `T`, with `$schema` and `title` first, then the
/// generated keys in their order.
pub(crate) fn schema_for<T: schemars::JsonSchema>(title: &str) -> Value {
    let schema = schemars::generate::SchemaSettings::draft2020_12()
        .into_generator()
        .into_root_schema_for::<T>();
    let body = match schema.to_value() {
        Value::Object(body) => body,
        other => return other,
    };
    let mut head = serde_json::Map::new();
    if let Some(meta) = body.get("$schema") {
        head.insert("$schema".into(), meta.clone());
    }
    head.insert("title".into(), Value::from(title));
    for (key, value) in body {
        if key != "$schema" && key != "title" {
            head.insert(key, value);
        }
    }
    Value::Object(head)
}

/// Why a map could not be read or written. Messages put the path last.
#[derive(Debug, thiserror::Error)]
pub enum MapError {
    #[error("cannot read the map: {source}: {}", path.display())]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot write: {source}: {}", path.display())]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("not a landmark map ({reason}): {}", path.display())]
    NotAMap { path: PathBuf, reason: String },
    #[error("landmark map schema version {found} is newer than this build reads ({MAP_SCHEMA_VERSION}): {}", path.display())]
    NewerVersion { path: PathBuf, found: u64 },
    #[error("landmark map schema version {found} is not supported: this build reads version {MAP_SCHEMA_VERSION}: {}", path.display())]
    UnsupportedVersion { path: PathBuf, found: u64 },
    #[error("invalid landmark map: {message}: {}", path.display())]
    Invalid { path: PathBuf, message: String },
    #[error("line {line}: {message}: {}", path.display())]
    CsvRow {
        path: PathBuf,
        line: usize,
        message: String,
    },
}

fn write_err(path: &Path) -> impl FnOnce(std::io::Error) -> MapError + '_ {
    move |source| MapError::Write {
        path: path.to_owned(),
        source,
    }
}

/// Writes `map.json`, `map.csv` and `map.geojson` into `dir` (which must exist), atomically each,
/// streamed through a buffer: a map of a sequence of millions of SEPs is never whole in memory
/// as text.
pub fn write_map_files(dir: &Path, map: &LandmarkMap) -> Result<(), MapError> {
    let csv_path = dir.join(MAP_CSV);
    write_atomic_streamed(&csv_path, |out| write_csv(map, out)).map_err(write_err(&csv_path))?;
    let geo_path = dir.join(MAP_GEOJSON);
    write_json_atomic(&geo_path, &geojson(map)).map_err(write_err(&geo_path))?;
    let json_path = dir.join(MAP_JSON);
    write_json_atomic(&json_path, map).map_err(write_err(&json_path))
}

/// One row per landmark:
/// `id,x_m,y_m,class,uncertain,frames_seen,frames_visible,mean_score,observations,spread_mm`.
pub fn map_csv(map: &LandmarkMap) -> String {
    let mut out = Vec::new();
    // Writing into memory cannot fail.
    let _ = write_csv(map, &mut out);
    String::from_utf8_lossy(&out).into_owned()
}

/// [`map_csv`], written into `out`.
fn write_csv(map: &LandmarkMap, out: &mut impl Write) -> std::io::Result<()> {
    out.write_all(
        b"id,x_m,y_m,class,uncertain,frames_seen,frames_visible,mean_score,observations,spread_mm\n",
    )?;
    for l in &map.landmarks {
        writeln!(
            out,
            "{},{},{},{},{},{},{},{},{},{}",
            l.id,
            l.x_m,
            l.y_m,
            l.class.as_deref().unwrap_or(""),
            l.uncertain,
            l.frames_seen,
            l.frames_visible,
            l.mean_score.map(|s| s.to_string()).unwrap_or_default(),
            l.observations,
            l.spread_mm.map(|s| s.to_string()).unwrap_or_default()
        )?;
    }
    Ok(())
}

/// A GeoJSON FeatureCollection of points, coordinates `[x_m, y_m]` in the map's local metric
/// frame (no `crs` member: RFC 7946 has none for local frames; GIS tools open it as planar
/// coordinates, to be given a local CRS in metres). The features are made one by one as it is
/// written.
pub fn geojson(map: &LandmarkMap) -> impl Serialize + '_ {
    FeatureCollection {
        kind: "FeatureCollection",
        name: format!("{} {}", map.dataset, map.sequence)
            .trim()
            .to_owned(),
        coordinate_frame: &map.coordinate_frame,
        features: Features(&map.landmarks),
    }
}

#[derive(Serialize)]
struct FeatureCollection<'a> {
    #[serde(rename = "type")]
    kind: &'static str,
    name: String,
    coordinate_frame: &'a CoordinateFrame,
    features: Features<'a>,
}

struct Features<'a>(&'a [Landmark]);

impl Serialize for Features<'_> {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.collect_seq(self.0.iter().map(|l| Feature {
            kind: "Feature",
            id: l.id,
            geometry: Geometry {
                kind: "Point",
                coordinates: [l.x_m, l.y_m],
            },
            properties: Properties {
                id: l.id,
                class: l.class.as_deref(),
                uncertain: l.uncertain,
                frames_seen: l.frames_seen,
                frames_visible: l.frames_visible,
                mean_score: l.mean_score,
            },
        }))
    }
}

#[derive(Serialize)]
struct Feature<'a> {
    #[serde(rename = "type")]
    kind: &'static str,
    id: u64,
    geometry: Geometry,
    properties: Properties<'a>,
}

#[derive(Serialize)]
struct Geometry {
    #[serde(rename = "type")]
    kind: &'static str,
    coordinates: [f64; 2],
}

#[derive(Serialize)]
struct Properties<'a> {
    id: u64,
    class: Option<&'a str>,
    uncertain: bool,
    frames_seen: usize,
    frames_visible: usize,
    mean_score: Option<f64>,
}

/// Reads a map: a folder holding `map.json`, a `.json` map file, or a `.csv` file with `x_m` and
/// `y_m` columns (optional `id` or `plant_id`, `class`, `uncertain`). A JSON map must say
/// `"format": "stemmark-landmark-map"` and a `schema_version` this build reads. A CSV map's
/// frame is that of the `sequence.json` beside it (its `field`), else `local`.
pub fn read_map(path: &Path) -> Result<LandmarkMap, MapError> {
    let file = if path.is_dir() {
        path.join(MAP_JSON)
    } else {
        path.to_owned()
    };
    let is_csv = file
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("csv"));
    let bytes = std::fs::read(&file).map_err(|source| MapError::Read {
        path: file.clone(),
        source,
    })?;
    if is_csv {
        read_csv_map(&file, &bytes)
    } else {
        parse_map_json(&file, &bytes)
    }
}

fn parse_map_json(path: &Path, bytes: &[u8]) -> Result<LandmarkMap, MapError> {
    let not_a_map = |reason: String| MapError::NotAMap {
        path: path.to_owned(),
        reason,
    };
    let value: Value = serde_json::from_slice(bytes).map_err(|e| {
        not_a_map(format!(
            "invalid JSON at line {}, column {}: {e}",
            e.line(),
            e.column()
        ))
    })?;
    match value.get("format").and_then(Value::as_str) {
        Some(MAP_FORMAT) => {}
        Some(other) => {
            return Err(not_a_map(format!(
                "its format is {other:?}, not {MAP_FORMAT:?}"
            )));
        }
        None => return Err(not_a_map(format!("no \"format\": {MAP_FORMAT:?}"))),
    }
    match value.get("schema_version").and_then(Value::as_u64) {
        Some(v) if v == u64::from(MAP_SCHEMA_VERSION) => {}
        Some(v) if v > u64::from(MAP_SCHEMA_VERSION) => {
            return Err(MapError::NewerVersion {
                path: path.to_owned(),
                found: v,
            });
        }
        Some(v) => {
            return Err(MapError::UnsupportedVersion {
                path: path.to_owned(),
                found: v,
            });
        }
        None => return Err(not_a_map("no integer \"schema_version\"".into())),
    }
    let map: LandmarkMap = serde_json::from_value(value).map_err(|e| MapError::Invalid {
        path: path.to_owned(),
        message: e.to_string(),
    })?;
    for l in &map.landmarks {
        if !(l.x_m.is_finite() && l.y_m.is_finite()) {
            return Err(MapError::Invalid {
                path: path.to_owned(),
                message: format!("landmark {} has a position that is not finite", l.id),
            });
        }
    }
    Ok(map)
}

fn read_csv_map(path: &Path, bytes: &[u8]) -> Result<LandmarkMap, MapError> {
    let row_err = |line: usize, message: String| MapError::CsvRow {
        path: path.to_owned(),
        line,
        message,
    };
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_reader(bytes);
    let headers = reader
        .headers()
        .map_err(|e| row_err(1, format!("cannot read the header row: {e}")))?
        .clone();
    let col = |name: &str| headers.iter().position(|h| h == name);
    let (Some(x_col), Some(y_col)) = (col("x_m"), col("y_m")) else {
        return Err(row_err(
            1,
            "a CSV map needs columns x_m and y_m (metres in the local frame)".into(),
        ));
    };
    let id_col = col("id").or_else(|| col("plant_id"));
    let class_col = col("class");
    let uncertain_col = col("uncertain");
    // A map.csv's own count, so a map read back from its CSV weighs as it did.
    let observations_col = col("observations");
    let mut landmarks = Vec::new();
    for (k, record) in reader.records().enumerate() {
        let record = record.map_err(|e| {
            let line = e.position().map_or(0, |p| p.line() as usize);
            row_err(line, format!("cannot read the row: {e}"))
        })?;
        let line = record.position().map_or(k + 2, |p| p.line() as usize);
        let number = |c: usize, name: &str| -> Result<f64, MapError> {
            let text = record.get(c).unwrap_or("");
            match text.parse::<f64>() {
                Ok(v) if v.is_finite() => Ok(v),
                _ => Err(row_err(
                    line,
                    format!("{name} {text:?} is not a finite number"),
                )),
            }
        };
        let id = match id_col {
            Some(c) => {
                let text = record.get(c).unwrap_or("");
                text.parse::<u64>()
                    .map_err(|_| row_err(line, format!("id {text:?} is not a whole number")))?
            }
            None => k as u64 + 1,
        };
        landmarks.push(Landmark {
            id,
            x_m: number(x_col, "x_m")?,
            y_m: number(y_col, "y_m")?,
            class: class_col
                .and_then(|c| record.get(c))
                .filter(|s| !s.is_empty())
                .map(Arc::from),
            uncertain: uncertain_col
                .and_then(|c| record.get(c))
                .is_some_and(|s| s == "true" || s == "1"),
            frames_seen: 0,
            frames_visible: 0,
            mean_score: None,
            observations: observations_col
                .and_then(|c| record.get(c))
                .and_then(|s| s.parse().ok())
                .unwrap_or(0),
            spread_mm: None,
            covariance_m2: None,
            sources: Vec::new(),
        });
    }
    let field = path
        .parent()
        .map(|dir| dir.join("sequence.json"))
        .and_then(|p| std::fs::read(p).ok())
        .and_then(|b| serde_json::from_slice::<Value>(&b).ok())
        .and_then(|v| v.get("field").and_then(Value::as_str).map(str::to_owned));
    let mut map = LandmarkMap::empty(
        CoordinateFrame::of_field(field.as_deref()),
        MapSource {
            kind: "csv".into(),
            path: Some(path.display().to_string()),
        },
    );
    map.landmarks = landmarks;
    Ok(map)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn versions_and_formats_are_checked() {
        let p = Path::new("m.json");
        let ok = serde_json::to_vec(&LandmarkMap::empty(
            CoordinateFrame::of_field(None),
            MapSource {
                kind: "annotations".into(),
                path: None,
            },
        ))
        .unwrap();
        assert!(parse_map_json(p, &ok).is_ok());
        let mut v: Value = serde_json::from_slice(&ok).unwrap();
        v["schema_version"] = json!(2);
        let e = parse_map_json(p, &serde_json::to_vec(&v).unwrap()).unwrap_err();
        assert!(e.to_string().contains("version 2 is newer"), "{e}");
        v["schema_version"] = json!(0);
        assert!(parse_map_json(p, &serde_json::to_vec(&v).unwrap()).is_err());
        v["format"] = json!("something");
        let e = parse_map_json(p, &serde_json::to_vec(&v).unwrap()).unwrap_err();
        assert!(e.to_string().contains("not a landmark map"), "{e}");
    }

    #[test]
    fn csv_maps() {
        let m = read_csv_map(
            Path::new("t.csv"),
            b"plant_id,class,x_m,y_m\n4,sugar_beet,1.5,0.25\n",
        )
        .unwrap();
        assert_eq!(m.landmarks.len(), 1);
        assert_eq!((m.landmarks[0].id, m.landmarks[0].x_m), (4, 1.5));
        assert_eq!(m.coordinate_frame.name, "local");
        let e = read_csv_map(Path::new("t.csv"), b"x_m,y_m\n1,2\n1,x\n").unwrap_err();
        assert!(e.to_string().starts_with("line 3:"), "{e}");
        // A map.csv read back keeps its landmarks' observations (the weights of a comparison).
        let mut map = LandmarkMap::empty(
            CoordinateFrame::of_field(None),
            MapSource {
                kind: "annotations".into(),
                path: None,
            },
        );
        map.landmarks = m.landmarks.clone();
        map.landmarks[0].observations = 3;
        map.landmarks[0].spread_mm = Some(1.25);
        let csv = map_csv(&map);
        assert!(csv.ends_with(",3,1.25\n"), "{csv}");
        let back = read_csv_map(Path::new("map.csv"), csv.as_bytes()).unwrap();
        assert_eq!(back.landmarks[0].observations, 3);
    }
}
