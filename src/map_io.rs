//! Likelihood and ground-truth maps on disk: float32 `.npy` of shape (H, W) in C order (DESIGN §2),
//! and false-colour previews of them.

use std::io::Cursor;
use std::path::{Path, PathBuf};

use ndarray::Array2;
use ndarray_npy::{ReadNpyExt, WriteNpyExt};

use crate::dataset::io::write_atomic;

#[derive(Debug, thiserror::Error)]
pub enum MapIoError {
    #[error("cannot read the map: {source}: {path}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("not a 2-D float32 or float64 .npy map ({reason}): {path}")]
    Format { path: PathBuf, reason: String },
    #[error("the map holds a value that is not a finite number at row {row}, column {col}: {path}")]
    NonFinite {
        path: PathBuf,
        row: usize,
        col: usize,
    },
    #[error("cannot write: {source}: {path}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
}

/// Reads a 2-D map. float64 maps (numpy's default) are accepted and converted to float32.
/// Non-finite values are refused, naming the first one.
pub fn read_map(path: &Path) -> Result<Array2<f32>, MapIoError> {
    let bytes = std::fs::read(path).map_err(|source| MapIoError::Read {
        path: path.to_owned(),
        source,
    })?;
    let map = match Array2::<f32>::read_npy(Cursor::new(&bytes)) {
        Ok(map) => map,
        Err(first) => match Array2::<f64>::read_npy(Cursor::new(&bytes)) {
            Ok(map) => map.mapv(|v| v as f32),
            Err(_) => {
                return Err(MapIoError::Format {
                    path: path.to_owned(),
                    reason: first.to_string(),
                });
            }
        },
    };
    if let Some(((row, col), _)) = map.indexed_iter().find(|(_, v)| !v.is_finite()) {
        return Err(MapIoError::NonFinite {
            path: path.to_owned(),
            row,
            col,
        });
    }
    Ok(map)
}

/// Writes a map as float32 `.npy`, atomically.
pub fn write_map(path: &Path, map: &Array2<f32>) -> Result<(), MapIoError> {
    let mut bytes = Vec::with_capacity(map.len() * 4 + 128);
    let encoded = map.as_standard_layout().write_npy(&mut bytes);
    write_encoded(path, encoded, &bytes)
}

/// Writes bytes that were encoded (or failed to be) for `path`, atomically; either failure is
/// a write error naming the file.
fn write_encoded<E: std::error::Error + Send + Sync + 'static>(
    path: &Path,
    encoded: Result<(), E>,
    bytes: &[u8],
) -> Result<(), MapIoError> {
    let write_error = |source| MapIoError::Write {
        path: path.to_owned(),
        source,
    };
    encoded.map_err(|e| write_error(std::io::Error::other(e)))?;
    write_atomic(path, bytes).map_err(write_error)
}

/// Colours a map with viridis, `lo` → dark blue, `hi` → yellow.
pub fn false_colour(map: &Array2<f32>, lo: f32, hi: f32) -> image::RgbImage {
    let (height, width) = map.dim();
    let span = if hi > lo { hi - lo } else { 1.0 };
    let mut out = image::RgbImage::new(width as u32, height as u32);
    for ((row, col), &v) in map.indexed_iter() {
        let t = f64::from(((v - lo) / span).clamp(0.0, 1.0));
        let c = colorous::VIRIDIS.eval_continuous(t);
        out.put_pixel(col as u32, row as u32, image::Rgb([c.r, c.g, c.b]));
    }
    out
}

/// Writes a viridis PNG preview of a likelihood map (values 0..1), atomically.
pub fn write_preview_png(path: &Path, map: &Array2<f32>) -> Result<(), MapIoError> {
    let img = false_colour(map, 0.0, 1.0);
    let mut bytes = Vec::new();
    let encoded = img.write_to(&mut Cursor::new(&mut bytes), image::ImageFormat::Png);
    write_encoded(path, encoded, &bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_float64() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.npy");
        let map = Array2::from_shape_fn((3, 4), |(r, c)| (r * 4 + c) as f32 / 12.0);
        write_map(&path, &map).unwrap();
        assert_eq!(read_map(&path).unwrap(), map);

        let path64 = dir.path().join("m64.npy");
        ndarray_npy::write_npy(&path64, &map.mapv(f64::from)).unwrap();
        assert_eq!(read_map(&path64).unwrap(), map);
    }

    #[test]
    fn refuses_nan_and_garbage() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("nan.npy");
        let mut map = Array2::<f32>::zeros((2, 2));
        map[[1, 0]] = f32::NAN;
        write_map(&path, &map).unwrap();
        let err = read_map(&path).unwrap_err().to_string();
        assert!(
            err.contains("row 1, column 0") && err.contains("nan.npy"),
            "{err}"
        );

        let bad = dir.path().join("bad.npy");
        std::fs::write(&bad, b"not numpy").unwrap();
        let err = read_map(&bad).unwrap_err().to_string();
        assert!(err.contains("bad.npy"), "{err}");

        let three_d = dir.path().join("3d.npy");
        ndarray_npy::write_npy(&three_d, &ndarray::Array3::<f32>::zeros((2, 2, 2))).unwrap();
        assert!(read_map(&three_d).is_err());
    }
}
