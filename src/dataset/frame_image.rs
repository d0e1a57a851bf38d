//! Reading a frame's RGB and NIR images (PNG, TIFF or JPEG) into one 4-channel, 8- or 16-bit image.

use std::path::Path;

use image::metadata::Orientation;
use image::{DynamicImage, ImageDecoder, ImageError, ImageReader};

use crate::dataset::error::{DatasetError, Size};
use crate::dataset::model::ImageSize;
use crate::dataset::tree::Frame;

/// A frame's pixels: interleaved RGB and a NIR plane, row-major, as stored (not rescaled).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FrameImage {
    pub width: u32,
    pub height: u32,
    /// 8 or 16: the range of the values is `0..=2^bit_depth - 1`.
    pub bit_depth: u8,
    /// `[r, g, b, r, g, b, ...]`, `3 * width * height` values.
    pub rgb: Vec<u16>,
    /// `width * height` values.
    pub nir: Vec<u16>,
    /// The bit depths of the RGB and the NIR file as read: a file shallower than `bit_depth` was
    /// widened to it (v × 257), and a pixel readout gives its values in the file's own units.
    pub source_depth: [u8; 2],
}

/// One of the four input channels of a frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Channel {
    Red,
    Green,
    Blue,
    Nir,
}

impl Channel {
    /// R, G, B, NIR: the network's input order (DESIGN §6).
    pub const ALL: [Channel; 4] = [Channel::Red, Channel::Green, Channel::Blue, Channel::Nir];
}

impl FrameImage {
    /// A value of channel group `which` (0: RGB, 1: NIR) in the units of the file it came from:
    /// a value widened from an 8-bit file back to 0–255.
    pub fn in_file_units(&self, which: usize, value: u16) -> u16 {
        let depth = self
            .source_depth
            .get(which)
            .copied()
            .unwrap_or(self.bit_depth);
        if depth < self.bit_depth {
            value / 257
        } else {
            value
        }
    }

    pub fn size(&self) -> ImageSize {
        ImageSize {
            width: self.width,
            height: self.height,
        }
    }

    /// The largest value a pixel can hold: 255 or 65535.
    pub fn max_value(&self) -> u16 {
        if self.bit_depth <= 8 { 255 } else { u16::MAX }
    }

    /// One channel as a row-major plane of `width * height` values in [0, 1] (value / max value).
    pub fn channel_f32(&self, channel: Channel) -> Vec<f32> {
        let scale = 1.0 / f32::from(self.max_value());
        match channel {
            Channel::Nir => self.nir.iter().map(|&v| f32::from(v) * scale).collect(),
            rgb => {
                let offset = match rgb {
                    Channel::Red => 0,
                    Channel::Green => 1,
                    _ => 2,
                };
                self.rgb
                    .iter()
                    .skip(offset)
                    .step_by(3)
                    .map(|&v| f32::from(v) * scale)
                    .collect()
            }
        }
    }
}

/// Reads a frame's RGB and NIR images.
///
/// RGB: 8- or 16-bit RGB or RGBA (alpha dropped). NIR: 8- or 16-bit gray or gray + alpha, or a
/// 3/4-channel image of which channel 0 is used. When one image is 8-bit and the other 16-bit,
/// the 8-bit one is widened exactly (v × 257, so 255 becomes 65535) and `bit_depth` is 16.
/// The two images must have the same size; a missing, truncated or corrupt file is an error
/// naming it.
pub fn load_frame_image(frame: &Frame) -> Result<FrameImage, DatasetError> {
    let rgb_image = read_png(&frame.rgb, "RGB image")?;
    let nir_image = read_png(&frame.nir, "NIR image")?;
    let rgb_size = Size(rgb_image.width(), rgb_image.height());
    let nir_size = Size(nir_image.width(), nir_image.height());
    if rgb_size != nir_size {
        return Err(DatasetError::RgbNirSizeMismatch {
            rgb: frame.rgb.clone(),
            rgb_size,
            nir: frame.nir.clone(),
            nir_size,
        });
    }
    let (rgb, rgb_depth) = rgb_values(&rgb_image, &frame.rgb)?;
    let (nir, nir_depth) = nir_values(&nir_image, &frame.nir)?;
    let bit_depth = rgb_depth.max(nir_depth);
    let widen = |values: Vec<u16>, depth: u8| {
        if depth < bit_depth {
            values.into_iter().map(|v| v * 257).collect()
        } else {
            values
        }
    };
    Ok(FrameImage {
        width: rgb_size.0,
        height: rgb_size.1,
        bit_depth,
        rgb: widen(rgb, rgb_depth),
        nir: widen(nir, nir_depth),
        source_depth: [rgb_depth, nir_depth],
    })
}

/// Decodes one image file (PNG, TIFF or JPEG, told by its signature), turned upright after its
/// EXIF orientation as LabelMe and image viewers show it, so a point placed on that view lands on
/// the same pixel here; `what` names it in errors (`"NIR image"`). A missing file is
/// [`DatasetError::Missing`]; a truncated or corrupt one [`DatasetError::Image`].
pub fn read_png(path: &Path, what: &'static str) -> Result<DynamicImage, DatasetError> {
    let (decoder, orientation) = decoder(path, what)?;
    let mut image = DynamicImage::from_decoder(decoder).map_err(|e| image_error(path, what, e))?;
    image.apply_orientation(orientation);
    Ok(image)
}

/// Width and height from an image header, without decoding the pixels, upright as
/// [`read_png`] returns the image.
pub fn read_png_size(path: &Path, what: &'static str) -> Result<ImageSize, DatasetError> {
    let (decoder, orientation) = decoder(path, what)?;
    let (width, height) = decoder.dimensions();
    Ok(if turns_sideways(orientation) {
        ImageSize {
            width: height,
            height: width,
        }
    } else {
        ImageSize { width, height }
    })
}

/// The decoder of an image file (its format told by its signature) and its EXIF orientation.
fn decoder(
    path: &Path,
    what: &'static str,
) -> Result<(impl ImageDecoder, Orientation), DatasetError> {
    let mut decoder = ImageReader::open(path)
        .map_err(|source| io_error(path, what, source))?
        .with_guessed_format()
        .map_err(|source| io_error(path, what, source))?
        .into_decoder()
        .map_err(|e| image_error(path, what, e))?;
    let orientation = decoder.orientation().unwrap_or(Orientation::NoTransforms);
    Ok((decoder, orientation))
}

/// Whether applying `orientation` swaps an image's width and height (EXIF orientations 5 to 8).
pub fn turns_sideways(orientation: Orientation) -> bool {
    matches!(
        orientation,
        Orientation::Rotate90
            | Orientation::Rotate270
            | Orientation::Rotate90FlipH
            | Orientation::Rotate270FlipH
    )
}

fn io_error(path: &Path, what: &'static str, source: std::io::Error) -> DatasetError {
    if source.kind() == std::io::ErrorKind::NotFound {
        DatasetError::Missing {
            what,
            path: path.to_owned(),
        }
    } else {
        DatasetError::Read {
            path: path.to_owned(),
            source,
        }
    }
}

fn image_error(path: &Path, what: &'static str, error: ImageError) -> DatasetError {
    match error {
        ImageError::IoError(source) if source.kind() != std::io::ErrorKind::UnexpectedEof => {
            io_error(path, what, source)
        }
        source => DatasetError::Image {
            path: path.to_owned(),
            source,
        },
    }
}

fn unsupported(path: &Path, what: &'static str, image: &DynamicImage, need: &str) -> DatasetError {
    DatasetError::UnsupportedImage {
        what,
        detail: format!("{:?} pixels, {need}", image.color()),
        path: path.to_owned(),
    }
}

pub(crate) fn rgb_values(
    image: &DynamicImage,
    path: &Path,
) -> Result<(Vec<u16>, u8), DatasetError> {
    let widen8 = |raw: &[u8], channels: usize| -> Vec<u16> {
        raw.chunks_exact(channels)
            .flat_map(|px| px.iter().take(3).map(|&v| u16::from(v)))
            .collect()
    };
    let keep16 = |raw: &[u16], channels: usize| -> Vec<u16> {
        raw.chunks_exact(channels)
            .flat_map(|px| px.iter().take(3).copied())
            .collect()
    };
    match image {
        DynamicImage::ImageRgb8(buf) => Ok((widen8(buf.as_raw(), 3), 8)),
        DynamicImage::ImageRgba8(buf) => Ok((widen8(buf.as_raw(), 4), 8)),
        DynamicImage::ImageRgb16(buf) => Ok((keep16(buf.as_raw(), 3), 16)),
        DynamicImage::ImageRgba16(buf) => Ok((keep16(buf.as_raw(), 4), 16)),
        other => Err(unsupported(
            path,
            "RGB",
            other,
            "an RGB image needs 3 (or 4 with alpha) channels of 8 or 16 bits",
        )),
    }
}

pub(crate) fn nir_values(
    image: &DynamicImage,
    path: &Path,
) -> Result<(Vec<u16>, u8), DatasetError> {
    let first8 = |raw: &[u8], channels: usize| -> Vec<u16> {
        raw.iter()
            .step_by(channels)
            .map(|&v| u16::from(v))
            .collect()
    };
    let first16 = |raw: &[u16], channels: usize| -> Vec<u16> {
        raw.iter().step_by(channels).copied().collect()
    };
    match image {
        DynamicImage::ImageLuma8(buf) => Ok((first8(buf.as_raw(), 1), 8)),
        DynamicImage::ImageLumaA8(buf) => Ok((first8(buf.as_raw(), 2), 8)),
        DynamicImage::ImageRgb8(buf) => Ok((first8(buf.as_raw(), 3), 8)),
        DynamicImage::ImageRgba8(buf) => Ok((first8(buf.as_raw(), 4), 8)),
        DynamicImage::ImageLuma16(buf) => Ok((first16(buf.as_raw(), 1), 16)),
        DynamicImage::ImageLumaA16(buf) => Ok((first16(buf.as_raw(), 2), 16)),
        DynamicImage::ImageRgb16(buf) => Ok((first16(buf.as_raw(), 3), 16)),
        DynamicImage::ImageRgba16(buf) => Ok((first16(buf.as_raw(), 4), 16)),
        other => Err(unsupported(
            path,
            "NIR",
            other,
            "a NIR image needs 8- or 16-bit gray (or channel 0 of a color image)",
        )),
    }
}

/// The pixel centres `(j + 0.5, i + 0.5)` of every non-zero pixel of a label image, row by row.
/// Gray or gray + alpha labels use channel 0; color labels count a pixel whose R, G or B is
/// non-zero (alpha is ignored). 8- and 16-bit images.
pub fn nonzero_pixel_centres(
    image: &DynamicImage,
    path: &Path,
) -> Result<Vec<[f64; 2]>, DatasetError> {
    let width = image.width() as usize;
    let (values, channels_used, channels): (Vec<u16>, usize, usize) = match image {
        DynamicImage::ImageLuma8(b) => (b.as_raw().iter().map(|&v| u16::from(v)).collect(), 1, 1),
        DynamicImage::ImageLumaA8(b) => (b.as_raw().iter().map(|&v| u16::from(v)).collect(), 1, 2),
        DynamicImage::ImageRgb8(b) => (b.as_raw().iter().map(|&v| u16::from(v)).collect(), 3, 3),
        DynamicImage::ImageRgba8(b) => (b.as_raw().iter().map(|&v| u16::from(v)).collect(), 3, 4),
        DynamicImage::ImageLuma16(b) => (b.as_raw().clone(), 1, 1),
        DynamicImage::ImageLumaA16(b) => (b.as_raw().clone(), 1, 2),
        DynamicImage::ImageRgb16(b) => (b.as_raw().clone(), 3, 3),
        DynamicImage::ImageRgba16(b) => (b.as_raw().clone(), 3, 4),
        other => {
            return Err(unsupported(
                path,
                "label",
                other,
                "a label image needs 8- or 16-bit integer pixels",
            ));
        }
    };
    if width == 0 {
        return Ok(Vec::new());
    }
    Ok(values
        .chunks_exact(channels)
        .enumerate()
        .filter(|(_, px)| px.iter().take(channels_used).any(|&v| v != 0))
        .map(|(k, _)| [(k % width) as f64 + 0.5, (k / width) as f64 + 0.5])
        .collect())
}
