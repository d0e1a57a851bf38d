//! TIFF files as multispectral cameras and GDAL write them, read with the `tiff` crate that the
//! `image` crate is built on, where `image` reads them wrongly or not at all:
//!
//! - a file of several pages (images): `image` silently reads page 0, so such a file is refused;
//! - 4 samples a pixel that are not RGB + alpha: RGB with an extra sample marked unspecified
//!   (`image` reads 3 of the 4), or 4 bands under MINISBLACK (GDAL's layout for a 4-band raster;
//!   `image` refuses it as "Unknown(32)"). Both hold RGB + NIR for `--rgbn`.

use std::path::Path;

use image::{DynamicImage, ImageBuffer, Rgba};
use tiff::decoder::{Decoder, DecodingResult, Limits};
use tiff::tags::Tag;

use super::IngestError;
use super::probe::MAX_DECODED_BYTES;

/// The most pages counted before a file is called multi-page anyway.
const MAX_PAGES_COUNTED: usize = 10_000;

/// What the first page's tags and the page count say.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TiffLayout {
    pub pages: usize,
    /// The first page's size.
    pub width: u32,
    pub height: u32,
    pub samples: u16,
    pub bits: u16,
    /// `PhotometricInterpretation`: 1 MINISBLACK, 2 RGB, 5 CMYK, …
    pub photometric: u16,
    /// `PlanarConfiguration`: 1 pixel-interleaved, 2 band-interleaved.
    pub planar: u16,
    /// `ExtraSamples`' first value: 0 unspecified, 1 associated alpha, 2 unassociated alpha.
    pub extra: Option<u16>,
}

impl TiffLayout {
    /// Four samples of 8 or 16 bits that `image` cannot read as RGBA: they are read here.
    pub fn four_bands(&self) -> bool {
        self.samples == 4
            && matches!(self.bits, 8 | 16)
            && match self.photometric {
                1 => true,
                2 => !matches!(self.extra, Some(1 | 2)),
                _ => false,
            }
    }
}

fn error(path: &Path, error: tiff::TiffError) -> IngestError {
    IngestError::image(
        path,
        format!("cannot decode the TIFF (truncated or corrupt?): {error}"),
    )
}

/// The decoder's limits: a decoded frame as large as `image`'s limits allow.
fn limits() -> Limits {
    let mut limits = Limits::default();
    limits.decoding_buffer_size = usize::try_from(MAX_DECODED_BYTES).unwrap_or(usize::MAX);
    limits
}

fn open(path: &Path) -> Result<Decoder<std::io::BufReader<std::fs::File>>, IngestError> {
    let file = std::fs::File::open(path).map_err(|source| IngestError::Read {
        path: path.to_owned(),
        source,
    })?;
    Ok(Decoder::new(std::io::BufReader::new(file))
        .map_err(|e| error(path, e))?
        .with_limits(limits()))
}

/// Reads the tags that matter here and counts the pages (their headers only).
pub fn layout(path: &Path) -> Result<TiffLayout, IngestError> {
    let mut decoder = open(path)?;
    let (width, height) = decoder.dimensions().map_err(|e| error(path, e))?;
    let mut tag = |tag: Tag, default: u16| -> Result<u16, IngestError> {
        Ok(decoder
            .find_tag_unsigned_vec::<u16>(tag)
            .map_err(|e| error(path, e))?
            .and_then(|v| v.first().copied())
            .unwrap_or(default))
    };
    let samples = tag(Tag::SamplesPerPixel, 1)?;
    let bits = tag(Tag::BitsPerSample, 1)?;
    let photometric = tag(Tag::PhotometricInterpretation, u16::MAX)?;
    let planar = tag(Tag::PlanarConfiguration, 1)?;
    let extra = decoder
        .find_tag_unsigned_vec::<u16>(Tag::ExtraSamples)
        .map_err(|e| error(path, e))?
        .and_then(|v| v.first().copied());
    let mut pages = 1;
    while decoder.more_images() && pages < MAX_PAGES_COUNTED {
        decoder.next_image().map_err(|e| error(path, e))?;
        pages += 1;
    }
    Ok(TiffLayout {
        pages,
        width,
        height,
        samples,
        bits,
        photometric,
        planar,
        extra,
    })
}

/// Sets the PhotometricInterpretation (tag 262, one SHORT) of a TIFF's first image directory in
/// its bytes (classic or BigTIFF, either byte order). Written by hand: no TIFF library here
/// rewrites one tag in place, and this is a few offsets. Returns whether the tag was found.
fn set_first_photometric(bytes: &mut [u8], value: u16) -> bool {
    let little = match bytes.get(..2) {
        Some(b"II") => true,
        Some(b"MM") => false,
        _ => return false,
    };
    let read = |bytes: &[u8], at: usize, len: usize| -> Option<u64> {
        let field = bytes.get(at..at.checked_add(len)?)?;
        let mut v = 0u64;
        for k in 0..len {
            let byte = u64::from(*field.get(if little { len - 1 - k } else { k })?);
            v = (v << 8) | byte;
        }
        Some(v)
    };
    let Some(version) = read(bytes, 2, 2) else {
        return false;
    };
    // (offset of the first directory, size of the entry count, entry size, value offset)
    let (ifd, count_len, entry_len, value_at) = match version {
        42 => (read(bytes, 4, 4), 2, 12, 8),
        43 => (read(bytes, 8, 8), 8, 20, 12),
        _ => return false,
    };
    let Some(ifd) = ifd.and_then(|v| usize::try_from(v).ok()) else {
        return false;
    };
    let Some(count) = read(bytes, ifd, count_len) else {
        return false;
    };
    for i in 0..count {
        let Some(entry) = usize::try_from(i)
            .ok()
            .and_then(|i| i.checked_mul(entry_len))
            .and_then(|o| o.checked_add(ifd + count_len))
        else {
            return false;
        };
        if read(bytes, entry, 2) != Some(262) {
            continue;
        }
        let encoded = if little {
            value.to_le_bytes()
        } else {
            value.to_be_bytes()
        };
        return match bytes.get_mut(entry + value_at..entry + value_at + 2) {
            Some(field) => {
                field.copy_from_slice(&encoded);
                true
            }
            None => false,
        };
    }
    false
}

/// Decodes a pixel-interleaved TIFF of [`TiffLayout::four_bands`] into a 4-channel image (its
/// samples in file order, in an RGBA buffer only as a container: the channel map says what
/// each holds).
pub fn decode_four_bands(path: &Path, layout: &TiffLayout) -> Result<DynamicImage, IngestError> {
    if layout.planar != 1 {
        return Err(IngestError::image(
            path,
            "a band-interleaved TIFF (PlanarConfiguration 2) of 4 bands: write it \
             pixel-interleaved (for example gdal_translate -co INTERLEAVE=PIXEL)",
        ));
    }
    let mut bytes = std::fs::read(path).map_err(|source| IngestError::Read {
        path: path.to_owned(),
        source,
    })?;
    // The tiff crate reads RGB as 3 samples and drops a 4th it is not told is alpha; read as
    // MINISBLACK, the same bytes come out as all 4 bands.
    if layout.photometric == 2 && !set_first_photometric(&mut bytes, 1) {
        return Err(IngestError::image(
            path,
            "cannot find the TIFF's PhotometricInterpretation tag (a malformed header?)",
        ));
    }
    let mut decoder = Decoder::new(std::io::Cursor::new(bytes))
        .map_err(|e| error(path, e))?
        .with_limits(limits());
    let (width, height) = (layout.width, layout.height);
    let size_error = || {
        IngestError::image(
            path,
            "the TIFF's pixel data does not hold 4 samples for every pixel",
        )
    };
    match decoder.read_image().map_err(|e| error(path, e))? {
        DecodingResult::U8(samples) => ImageBuffer::<Rgba<u8>, _>::from_raw(width, height, samples)
            .map(DynamicImage::ImageRgba8)
            .ok_or_else(size_error),
        DecodingResult::U16(samples) => {
            ImageBuffer::<Rgba<u16>, _>::from_raw(width, height, samples)
                .map(DynamicImage::ImageRgba16)
                .ok_or_else(size_error)
        }
        _ => Err(IngestError::image(
            path,
            "frames need 8- or 16-bit integer samples",
        )),
    }
}
