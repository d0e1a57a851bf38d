//! Camera poses of a sequence: `sequences/<seq>/poses.csv` (DESIGN §3, §4.6).
//!
//! A CSV file with a header row. Required columns, in any order: `frame` (the frame's name, the
//! RGB image's file stem), `x_m`, `y_m` (position in the local metric frame, metres) and
//! `yaw_rad` (heading, radians). Optional: the position covariance `cov_xx_m2`, `cov_xy_m2`,
//! `cov_yy_m2` (all three or none; square metres) and `cov_yaw_rad2`. Other columns are ignored.
//!
//! Every value must be a finite number; a frame may appear once; a covariance must be positive
//! semi-definite. A row that breaks a rule is an error naming the file and the line (1-based,
//! the header is line 1). Poses for frames the sequence does not have, and frames without a pose,
//! are not errors of the file: [`PoseTable::coverage`] counts them, validation warns about them
//! and map building skips frames without a pose.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// The file name of a sequence's poses.
pub const POSES_FILE: &str = "poses.csv";

/// One frame's pose in the local metric frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FramePose {
    pub x_m: f64,
    pub y_m: f64,
    pub yaw_rad: f64,
    /// Position covariance `[xx, xy, yy]`, m², where given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub covariance_m2: Option<[f64; 3]>,
    /// Yaw variance, rad², where given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub yaw_variance_rad2: Option<f64>,
}

impl FramePose {
    pub fn new(x_m: f64, y_m: f64, yaw_rad: f64) -> Self {
        Self {
            x_m,
            y_m,
            yaw_rad,
            covariance_m2: None,
            yaw_variance_rad2: None,
        }
    }
}

/// The poses of one sequence, by frame name.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PoseTable {
    pub path: PathBuf,
    pub poses: BTreeMap<String, FramePose>,
    /// The line each frame's pose is on, for messages.
    pub lines: BTreeMap<String, usize>,
}

/// How a pose table covers a sequence's frames.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct PoseCoverage {
    /// Frames of the sequence without a pose, in the sequence's order.
    pub frames_without_pose: Vec<String>,
    /// Poses naming a frame the sequence does not have, with their lines, in file order.
    pub unknown_frames: Vec<(String, usize)>,
}

impl PoseTable {
    pub fn get(&self, frame: &str) -> Option<&FramePose> {
        self.poses.get(frame)
    }

    pub fn len(&self) -> usize {
        self.poses.len()
    }

    pub fn is_empty(&self) -> bool {
        self.poses.is_empty()
    }

    /// Which of `frames` have no pose, and which poses name no frame of `frames`.
    pub fn coverage<'a>(&self, frames: impl IntoIterator<Item = &'a str>) -> PoseCoverage {
        let mut known = std::collections::BTreeSet::new();
        let mut frames_without_pose = Vec::new();
        for frame in frames {
            known.insert(frame);
            if !self.poses.contains_key(frame) {
                frames_without_pose.push(frame.to_owned());
            }
        }
        let mut unknown_frames: Vec<(String, usize)> = self
            .lines
            .iter()
            .filter(|(name, _)| !known.contains(name.as_str()))
            .map(|(name, &line)| (name.clone(), line))
            .collect();
        unknown_frames.sort_by_key(|(_, line)| *line);
        PoseCoverage {
            frames_without_pose,
            unknown_frames,
        }
    }
}

/// The largest |x| or |y| of a pose, in metres: ten thousand kilometres, beyond any field in any
/// projected coordinate system (UTM northings stay under 10^7 m); a larger value is a unit or
/// parsing mistake, and would lose every centimetre to float precision.
pub const MAX_POSITION_M: f64 = 1e7;
/// The largest |yaw| in radians: a thousand turns; more is a unit mistake (degrees × 1000?).
pub const MAX_YAW_RAD: f64 = 1e4;

/// Why a pose file could not be read. Messages put the path last.
#[derive(Debug, thiserror::Error)]
pub enum PoseError {
    #[error("cannot read the poses: {source}: {}", path.display())]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("line {line}: {message} in {}", path.display())]
    Row {
        path: PathBuf,
        line: usize,
        message: String,
    },
}

impl PoseError {
    pub fn path(&self) -> &Path {
        match self {
            PoseError::Read { path, .. } | PoseError::Row { path, .. } => path,
        }
    }

    /// The line the error is on, if it is about one.
    pub fn line(&self) -> Option<usize> {
        match self {
            PoseError::Read { .. } => None,
            PoseError::Row { line, .. } => Some(*line),
        }
    }

    /// The message without the file and the line.
    pub fn message(&self) -> String {
        match self {
            PoseError::Read { source, .. } => format!("cannot read the poses: {source}"),
            PoseError::Row { message, .. } => message.clone(),
        }
    }
}

const REQUIRED: [&str; 4] = ["frame", "x_m", "y_m", "yaw_rad"];
const COVARIANCE: [&str; 3] = ["cov_xx_m2", "cov_xy_m2", "cov_yy_m2"];
const YAW_VARIANCE: &str = "cov_yaw_rad2";

/// Reads a pose file (see the module documentation for the format and its rules).
pub fn read_poses(path: &Path) -> Result<PoseTable, PoseError> {
    let bytes = std::fs::read(path).map_err(|source| PoseError::Read {
        path: path.to_owned(),
        source,
    })?;
    parse_poses(path, &bytes)
}

/// Parses the bytes of a pose file; `path` is only used in messages.
pub fn parse_poses(path: &Path, bytes: &[u8]) -> Result<PoseTable, PoseError> {
    let row_error = |line: usize, message: String| PoseError::Row {
        path: path.to_owned(),
        line,
        message,
    };
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(true)
        .flexible(false)
        .trim(csv::Trim::All)
        .from_reader(bytes);
    let headers = reader
        .headers()
        .map_err(|e| row_error(1, format!("cannot read the header row: {e}")))?
        .clone();
    let column = |name: &str| headers.iter().position(|h| h == name);
    let mut required = [0usize; 4];
    for (slot, name) in required.iter_mut().zip(REQUIRED) {
        *slot = column(name).ok_or_else(|| {
            row_error(
                1,
                format!(
                    "the header has no column {name:?} (required: {}; found: {})",
                    REQUIRED.join(", "),
                    headers.iter().collect::<Vec<_>>().join(", ")
                ),
            )
        })?;
    }
    let covariance: Vec<Option<usize>> = COVARIANCE.iter().map(|n| column(n)).collect();
    let covariance = match covariance.as_slice() {
        [Some(a), Some(b), Some(c)] => Some([*a, *b, *c]),
        [None, None, None] => None,
        _ => {
            return Err(row_error(
                1,
                format!(
                    "the position covariance needs all three columns {} or none",
                    COVARIANCE.join(", ")
                ),
            ));
        }
    };
    let yaw_variance = column(YAW_VARIANCE);
    let [frame_col, x_col, y_col, yaw_col] = required;

    let mut table = PoseTable {
        path: path.to_owned(),
        ..PoseTable::default()
    };
    for record in reader.records() {
        let record = record.map_err(|e| {
            let line = e.position().map_or(0, |p| p.line() as usize);
            let message = match e.kind() {
                csv::ErrorKind::UnequalLengths {
                    expected_len, len, ..
                } => format!("the row has {len} fields, the header {expected_len}"),
                _ => format!("cannot read the row: {e}"),
            };
            row_error(line, message)
        })?;
        let line = record.position().map_or(0, |p| p.line() as usize);
        let field = |col: usize| record.get(col).unwrap_or("");
        let frame = field(frame_col);
        if frame.is_empty() {
            return Err(row_error(line, "the frame name is empty".into()));
        }
        let number = |col: usize, name: &str| -> Result<f64, PoseError> {
            let text = field(col);
            let value: f64 = text.parse().map_err(|_| {
                row_error(
                    line,
                    format!("frame {frame}: {name} {text:?} is not a number"),
                )
            })?;
            if value.is_finite() {
                Ok(value)
            } else {
                Err(row_error(
                    line,
                    format!("frame {frame}: {name} is {text}, not a finite number"),
                ))
            }
        };
        let position = |col: usize, name: &str| -> Result<f64, PoseError> {
            let value = number(col, name)?;
            if value.abs() <= MAX_POSITION_M {
                Ok(value)
            } else {
                Err(row_error(
                    line,
                    format!(
                        "frame {frame}: {name} is {value:e} m, outside any field (at most \
                         ±{MAX_POSITION_M:e} m from the origin)"
                    ),
                ))
            }
        };
        let yaw = number(yaw_col, "yaw_rad")?;
        if yaw.abs() > MAX_YAW_RAD {
            return Err(row_error(
                line,
                format!(
                    "frame {frame}: yaw_rad is {yaw:e}, not an angle in radians (at most \
                     ±{MAX_YAW_RAD:e})"
                ),
            ));
        }
        let mut pose = FramePose::new(position(x_col, "x_m")?, position(y_col, "y_m")?, yaw);
        if let Some([a, b, c]) = covariance {
            let cov = [
                number(a, COVARIANCE[0])?,
                number(b, COVARIANCE[1])?,
                number(c, COVARIANCE[2])?,
            ];
            let [xx, xy, yy] = cov;
            if xx < 0.0 || yy < 0.0 || xx * yy - xy * xy < -1e-12 * (xx * yy).abs().max(1e-30) {
                return Err(row_error(
                    line,
                    format!(
                        "frame {frame}: the position covariance [[{xx}, {xy}], [{xy}, {yy}]] is \
                         not positive semi-definite"
                    ),
                ));
            }
            pose.covariance_m2 = Some(cov);
        }
        if let Some(col) = yaw_variance {
            let v = number(col, YAW_VARIANCE)?;
            if v < 0.0 {
                return Err(row_error(
                    line,
                    format!("frame {frame}: the yaw variance {v} is negative"),
                ));
            }
            pose.yaw_variance_rad2 = Some(v);
        }
        if let Some(first) = table.lines.get(frame) {
            return Err(row_error(
                line,
                format!("frame {frame} has a second pose (the first is on line {first})"),
            ));
        }
        table.lines.insert(frame.to_owned(), line);
        table.poses.insert(frame.to_owned(), pose);
    }
    Ok(table)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<PoseTable, PoseError> {
        parse_poses(Path::new("poses.csv"), text.as_bytes())
    }

    #[test]
    fn reads_required_and_optional_columns() {
        let t = parse(
            "frame,x_m,y_m,yaw_rad,cov_xx_m2,cov_xy_m2,cov_yy_m2,extra\n\
             a,1,2,0.5,1e-5,0,1e-5,x\n\
             b, 3 ,4,-0.5,1e-5,1e-6,2e-5,y\n",
        )
        .unwrap();
        assert_eq!(t.len(), 2);
        let b = t.get("b").unwrap();
        assert_eq!((b.x_m, b.y_m, b.yaw_rad), (3.0, 4.0, -0.5));
        assert_eq!(b.covariance_m2, Some([1e-5, 1e-6, 2e-5]));
        assert_eq!(t.lines.get("b"), Some(&3));
    }

    #[test]
    fn bad_rows_name_the_line() {
        let cases = [
            ("frame,x_m,y_m\na,1,2\n", 1, "no column \"yaw_rad\""),
            (
                "frame,x_m,y_m,yaw_rad\na,1,2,0\nb,1,x,0\n",
                3,
                "y_m \"x\" is not a number",
            ),
            (
                "frame,x_m,y_m,yaw_rad\na,1,NaN,0\n",
                2,
                "not a finite number",
            ),
            (
                "frame,x_m,y_m,yaw_rad\na,1,inf,0\n",
                2,
                "not a finite number",
            ),
            (
                "frame,x_m,y_m,yaw_rad\na,1,2,0\na,1,2,0\n",
                3,
                "second pose",
            ),
            (
                "frame,x_m,y_m,yaw_rad\na,1,2\n",
                2,
                "3 fields, the header 4",
            ),
            ("frame,x_m,y_m,yaw_rad\n,1,2,0\n", 2, "frame name is empty"),
            (
                "frame,x_m,y_m,yaw_rad,cov_xx_m2,cov_xy_m2,cov_yy_m2\na,1,2,0,1,2,1\n",
                2,
                "not positive semi-definite",
            ),
            (
                "frame,x_m,y_m,yaw_rad,cov_xx_m2\na,1,2,0,1\n",
                1,
                "all three",
            ),
        ];
        for (text, line, needle) in cases {
            let error = parse(text).unwrap_err();
            assert_eq!(error.line(), Some(line), "{text}: {error}");
            let shown = error.to_string();
            assert!(shown.contains(needle), "{shown}");
            assert!(shown.ends_with("poses.csv"), "{shown}");
            assert!(shown.starts_with(&format!("line {line}:")), "{shown}");
        }
    }

    #[test]
    fn coverage_counts_both_ways() {
        let t = parse("frame,x_m,y_m,yaw_rad\nb,0,0,0\nzz,0,0,0\na,0,0,0\n").unwrap();
        let c = t.coverage(["a", "b", "c"]);
        assert_eq!(c.frames_without_pose, vec!["c".to_owned()]);
        assert_eq!(c.unknown_frames, vec![("zz".to_owned(), 3)]);
    }
}
