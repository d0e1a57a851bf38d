//! What an image file holds, read from its header under size limits, so that a file whose
//! header claims 60,000×60,000 px is refused before anything is allocated.

use std::path::{Path, PathBuf};

use image::metadata::Orientation;
use image::{ColorType, DynamicImage, ImageDecoder, ImageFormat, ImageReader, Limits};

use crate::dataset::turns_sideways;

use crate::ingest::{IngestError, tiff_bands};

/// The largest width or height of a frame read here.
pub const MAX_SIDE_PX: u32 = 20_000;
/// The most memory one decoded frame may take (16-bit RGBA at 8192×8192).
pub const MAX_DECODED_BYTES: u64 = 512 * 1024 * 1024;

/// File extensions of the images we read: PNG, TIFF and JPEG.
pub const IMAGE_EXTENSIONS: [&str; 5] = ["png", "tif", "tiff", "jpg", "jpeg"];

/// Whether `path` has one of [`IMAGE_EXTENSIONS`] (any case).
pub fn is_image_name(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| IMAGE_EXTENSIONS.iter().any(|x| e.eq_ignore_ascii_case(x)))
}

/// An image's header.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ImageInfo {
    pub path: PathBuf,
    pub width: u32,
    pub height: u32,
    /// 1 gray, 2 gray + a second sample, 3 RGB, 4 RGBA (or RGB + NIR).
    pub channels: u8,
    /// 8 or 16.
    pub bit_depth: u8,
    pub format: ImageFormat,
    /// The EXIF orientation the file carries; `width` and `height` are those of the upright
    /// image, as the dataset reads it.
    pub orientation: Orientation,
    /// A TIFF of 4 bands that is not RGB + alpha (read by [`super::tiff_bands`]): its channels
    /// need a channel map to mean anything.
    pub four_band_tiff: bool,
}

fn limits() -> Limits {
    let mut limits = Limits::default();
    limits.max_image_width = Some(MAX_SIDE_PX);
    limits.max_image_height = Some(MAX_SIDE_PX);
    limits.max_alloc = Some(MAX_DECODED_BYTES);
    limits
}

fn reader(path: &Path) -> Result<ImageReader<std::io::BufReader<std::fs::File>>, IngestError> {
    let len = std::fs::metadata(path)
        .map_err(|source| IngestError::Read {
            path: path.to_owned(),
            source,
        })?
        .len();
    if len == 0 {
        return Err(IngestError::image(path, "the file is empty (0 bytes)"));
    }
    let mut reader = ImageReader::open(path)
        .and_then(ImageReader::with_guessed_format)
        .map_err(|source| IngestError::Read {
            path: path.to_owned(),
            source,
        })?;
    if reader.format().is_none() {
        return Err(IngestError::image(
            path,
            "not a PNG, TIFF or JPEG image (unknown file signature)",
        ));
    }
    reader.limits(limits());
    Ok(reader)
}

fn decode_error(path: &Path, error: image::ImageError) -> IngestError {
    let detail = match error {
        image::ImageError::Limits(_) => format!(
            "the image is too large: stemmark reads frames up to {MAX_SIDE_PX}×{MAX_SIDE_PX} px \
             and {} MiB decoded ({error})",
            MAX_DECODED_BYTES / (1024 * 1024)
        ),
        image::ImageError::Unsupported(e) => format!(
            "the image's pixel layout is not supported ({e}); frames need 1 (gray), 3 (RGB) or 4 \
             (RGBA, or RGB + NIR) samples per pixel of 8 or 16 bits"
        ),
        other => format!("cannot decode the image (truncated or corrupt?): {other}"),
    };
    IngestError::image(path, detail)
}

/// Refuses a size that has no pixels or is beyond the limits (for files read without `image`'s
/// limits).
fn check_side(path: &Path, width: u32, height: u32) -> Result<(), IngestError> {
    if width == 0 || height == 0 {
        return Err(IngestError::image(
            path,
            "the image has no pixels (0 wide or high)",
        ));
    }
    if width > MAX_SIDE_PX
        || height > MAX_SIDE_PX
        || u64::from(width) * u64::from(height) * 8 > MAX_DECODED_BYTES
    {
        return Err(IngestError::image(
            path,
            format!(
                "the image is too large ({width}×{height} px): stemmark reads frames up to \
                 {MAX_SIDE_PX}×{MAX_SIDE_PX} px and {} MiB decoded",
                MAX_DECODED_BYTES / (1024 * 1024)
            ),
        ));
    }
    Ok(())
}

/// Reads the header of `path` (nothing is decoded): size, channels, bit depth, format.
pub fn probe(path: &Path) -> Result<ImageInfo, IngestError> {
    let reader = reader(path)?;
    let format = reader.format().unwrap_or(ImageFormat::Png);
    if format == ImageFormat::Tiff {
        let layout = tiff_bands::layout(path)?;
        if layout.pages > 1 {
            return Err(IngestError::image(
                path,
                format!(
                    "a TIFF of {} pages (images): stemmark reads one image a file and would take \
                     the first alone; save each frame's page, or each band, as its own file",
                    layout.pages
                ),
            ));
        }
        if layout.four_bands() {
            check_side(path, layout.width, layout.height)?;
            return Ok(ImageInfo {
                path: path.to_owned(),
                width: layout.width,
                height: layout.height,
                channels: 4,
                bit_depth: u8::try_from(layout.bits).unwrap_or(16),
                format,
                orientation: Orientation::NoTransforms,
                four_band_tiff: true,
            });
        }
    }
    let mut decoder = reader.into_decoder().map_err(|e| decode_error(path, e))?;
    let orientation = decoder.orientation().unwrap_or(Orientation::NoTransforms);
    let (width, height) = if turns_sideways(orientation) {
        let (w, h) = decoder.dimensions();
        (h, w)
    } else {
        decoder.dimensions()
    };
    let (channels, bit_depth) = match decoder.color_type() {
        ColorType::L8 => (1, 8),
        ColorType::La8 => (2, 8),
        ColorType::Rgb8 => (3, 8),
        ColorType::Rgba8 => (4, 8),
        ColorType::L16 => (1, 16),
        ColorType::La16 => (2, 16),
        ColorType::Rgb16 => (3, 16),
        ColorType::Rgba16 => (4, 16),
        other => {
            return Err(IngestError::image(
                path,
                format!("{other:?} pixels: frames need 8- or 16-bit integer samples"),
            ));
        }
    };
    if width == 0 || height == 0 {
        return Err(IngestError::image(
            path,
            "the image has no pixels (0 wide or high)",
        ));
    }
    Ok(ImageInfo {
        path: path.to_owned(),
        width,
        height,
        channels,
        bit_depth,
        format,
        orientation,
        four_band_tiff: false,
    })
}

/// Decodes `path` under the same limits as [`probe`], turned upright after its EXIF orientation.
pub fn decode(path: &Path) -> Result<DynamicImage, IngestError> {
    let reader = reader(path)?;
    if reader.format() == Some(ImageFormat::Tiff) {
        let layout = tiff_bands::layout(path)?;
        if layout.four_bands() {
            return tiff_bands::decode_four_bands(path, &layout);
        }
    }
    let mut decoder = reader.into_decoder().map_err(|e| decode_error(path, e))?;
    // `ImageReader::decode` would reserve this under the limits; `into_decoder` leaves it to us.
    if decoder.total_bytes() > MAX_DECODED_BYTES {
        return Err(decode_error(
            path,
            image::ImageError::Limits(image::error::LimitError::from_kind(
                image::error::LimitErrorKind::InsufficientMemory,
            )),
        ));
    }
    let orientation = decoder.orientation().unwrap_or(Orientation::NoTransforms);
    let mut image = DynamicImage::from_decoder(decoder).map_err(|e| decode_error(path, e))?;
    image.apply_orientation(orientation);
    Ok(image)
}

/// The samples of `image` as 16-bit values (8-bit ones as they are, not widened), with the
/// number of channels and the bit depth.
pub fn samples(image: &DynamicImage, path: &Path) -> Result<(Vec<u16>, usize, u8), IngestError> {
    let wide = |raw: &[u8]| raw.iter().map(|&v| u16::from(v)).collect::<Vec<u16>>();
    Ok(match image {
        DynamicImage::ImageLuma8(b) => (wide(b.as_raw()), 1, 8),
        DynamicImage::ImageLumaA8(b) => (wide(b.as_raw()), 2, 8),
        DynamicImage::ImageRgb8(b) => (wide(b.as_raw()), 3, 8),
        DynamicImage::ImageRgba8(b) => (wide(b.as_raw()), 4, 8),
        DynamicImage::ImageLuma16(b) => (b.as_raw().clone(), 1, 16),
        DynamicImage::ImageLumaA16(b) => (b.as_raw().clone(), 2, 16),
        DynamicImage::ImageRgb16(b) => (b.as_raw().clone(), 3, 16),
        DynamicImage::ImageRgba16(b) => (b.as_raw().clone(), 4, 16),
        other => {
            return Err(IngestError::image(
                path,
                format!(
                    "{:?} pixels: frames need 8- or 16-bit integer samples",
                    other.color()
                ),
            ));
        }
    })
}

/// The first pixel (x, y) of a 3- or 4-channel image whose first three channels differ.
pub fn first_colour_pixel(values: &[u16], channels: usize, width: u32) -> Option<(u32, u32)> {
    let width = width.max(1) as usize;
    values
        .chunks_exact(channels.max(1))
        .position(|px| matches!(px, [a, b, c, ..] if a != b || b != c))
        .map(|k| ((k % width) as u32, (k / width) as u32))
}
