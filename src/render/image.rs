//! RGB8 images: what the renderer produces, hashes and writes as PNG.

use std::collections::BTreeMap;
use std::io::{BufWriter, Write};
use std::path::Path;

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use super::RenderError;

/// How a run's stored frames are PNG-compressed (`vsn record --image-compression`): every level
/// is lossless PNG, decoding to the same pixels; the levels trade encoding time for bytes
/// (docs/recording.md measures them). A run records its level, so replay re-encodes its frames
/// to the same bytes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ImageCompression {
    /// fdeflate with adaptive row filters: the fastest encoding that still compresses well (the
    /// default of new runs).
    #[default]
    Fast,
    /// zlib level 6 with adaptive row filters (the `png` crate's default): what runs recorded
    /// before the level was a setting used, and what a manifest without one means.
    Balanced,
    /// zlib level 9 with adaptive row filters: the smallest files, slowest to write.
    Small,
}

impl ImageCompression {
    /// Every level, in the order the CLI lists them.
    pub const ALL: [ImageCompression; 3] =
        [ImageCompression::Fast, ImageCompression::Balanced, ImageCompression::Small];

    /// Its name, as the CLI and manifests spell it.
    pub fn name(self) -> &'static str {
        match self {
            ImageCompression::Fast => "fast",
            ImageCompression::Balanced => "balanced",
            ImageCompression::Small => "small",
        }
    }

    /// Parses a name ([`ImageCompression::name`]); the error says what is accepted.
    pub fn parse(text: &str) -> Result<ImageCompression, String> {
        ImageCompression::ALL.into_iter().find(|c| c.name() == text).ok_or_else(|| {
            format!(
                "image compression '{text}' (accepted: {})",
                ImageCompression::ALL.map(ImageCompression::name).join(", ")
            )
        })
    }

    /// Whether a steps table compresses its column of these PNGs again (zstd): not at `fast`
    /// (the fastest to write), at the others (a few per cent on top of the column's dictionary,
    /// which already stores a repeated view once, as docs/recording.md measures).
    pub fn column_zstd(self) -> bool {
        self != ImageCompression::Fast
    }

    /// The `png` crate's DEFLATE setting and row filter of this level.
    pub fn settings(self) -> (png::DeflateCompression, png::Filter) {
        match self {
            ImageCompression::Fast => (png::DeflateCompression::FdeflateUltraFast, png::Filter::Adaptive),
            ImageCompression::Balanced => (png::DeflateCompression::Level(6), png::Filter::Adaptive),
            ImageCompression::Small => (png::DeflateCompression::Level(9), png::Filter::Adaptive),
        }
    }
}

/// PNG-encodes an episode's frames, each distinct frame once. A frame is known by its SHA-256
/// (the observation hash) and its PNG is a function of its pixels, so a view seen again in the
/// episode takes the bytes of the step that first showed it instead of being encoded again: the
/// same bytes, for about half the work on a random walk (46 % of a `vsn-s3` random episode's
/// frames are distinct). It keeps step numbers, not bytes: the rows already hold the PNGs.
#[derive(Debug)]
pub struct EpisodePngs {
    compression: ImageCompression,
    first_step: BTreeMap<[u8; 32], usize>,
}

impl EpisodePngs {
    /// An empty cache for frames encoded at `compression`.
    pub fn new(compression: ImageCompression) -> Self {
        EpisodePngs { compression, first_step: BTreeMap::new() }
    }

    /// The PNG of `image` (SHA-256 `hash`), shown at `step`: the PNG that `stored` gives for
    /// the step that first showed the same frame (shared, not copied), else newly encoded.
    pub fn png(
        &mut self,
        step: usize,
        hash: &[u8; 32],
        image: &Image,
        stored: impl FnOnce(usize) -> Option<bytes::Bytes>,
    ) -> Result<bytes::Bytes, RenderError> {
        if let Some(bytes) = self.first_step.get(hash).and_then(|&first| stored(first)) {
            return Ok(bytes);
        }
        let png = image.to_png_with(self.compression)?;
        self.first_step.insert(*hash, step);
        Ok(png.into())
    }
}

/// The distinct byte strings among `pngs`, in the order each first appears, and for each of
/// `pngs` the index of its bytes among them. PNG decoding is a function of the bytes, so a view
/// shown again (a blocked move, a turn undone) need be decoded only once.
pub fn distinct_pngs<'a>(pngs: impl IntoIterator<Item = &'a [u8]>) -> (Vec<&'a [u8]>, Vec<usize>) {
    let mut slot_of: BTreeMap<&[u8], usize> = BTreeMap::new();
    let mut distinct = Vec::new();
    let slots = pngs
        .into_iter()
        .map(|png| {
            *slot_of.entry(png).or_insert_with(|| {
                distinct.push(png);
                distinct.len() - 1
            })
        })
        .collect();
    (distinct, slots)
}

/// A row-major RGB8 image, row 0 at the top.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Image {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// `width · height · 3` bytes, R G B per pixel.
    pub rgb: Vec<u8>,
}

impl Image {
    /// An image filled with one colour.
    pub fn filled(width: usize, height: usize, rgb: [u8; 3]) -> Self {
        Image { width, height, rgb: rgb.repeat(width * height) }
    }

    /// SHA-256 of the pixel bytes, prefixed with the dimensions (u32 little-endian each).
    pub fn sha256(&self) -> [u8; 32] {
        let mut h = Sha256::new();
        h.update((self.width as u32).to_le_bytes());
        h.update((self.height as u32).to_le_bytes());
        h.update(&self.rgb);
        h.finalize().into()
    }

    /// The pixel at (x, y).
    pub fn pixel(&self, x: usize, y: usize) -> [u8; 3] {
        let i = (y * self.width + x) * 3;
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }

    /// Encodes the image as an 8-bit RGB PNG at the `png` crate's default level
    /// ([`ImageCompression::Balanced`]).
    pub fn to_png(&self) -> Result<Vec<u8>, RenderError> {
        self.to_png_with(ImageCompression::Balanced)
    }

    /// Encodes the image as an 8-bit RGB PNG at `compression` (lossless at every level).
    pub fn to_png_with(&self, compression: ImageCompression) -> Result<Vec<u8>, RenderError> {
        let mut out = Vec::with_capacity(self.rgb.len() / 2 + 64);
        let err = |e: png::EncodingError| RenderError::Io { path: "(memory)".to_string(), message: e.to_string() };
        let mut encoder = png::Encoder::new(&mut out, self.width as u32, self.height as u32);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        let (deflate, filter) = compression.settings();
        encoder.set_deflate_compression(deflate);
        encoder.set_filter(filter);
        let mut writer = encoder.write_header().map_err(err)?;
        writer.write_image_data(&self.rgb).map_err(err)?;
        writer.finish().map_err(err)?;
        Ok(out)
    }

    /// Reads a PNG file as RGB8 (grey, palette, alpha and 16-bit images are converted; alpha
    /// is dropped).
    pub fn read_png(path: &Path) -> Result<Image, RenderError> {
        let err = |m: String| RenderError::Read { path: path.display().to_string(), message: m };
        let bytes = std::fs::read(path).map_err(|e| err(e.to_string()))?;
        Image::from_png(&bytes).map_err(err)
    }

    /// Decodes PNG bytes as RGB8 (as [`Image::read_png`] does); the error says what is wrong.
    pub fn from_png(bytes: &[u8]) -> Result<Image, String> {
        let mut decoder = png::Decoder::new(std::io::Cursor::new(bytes));
        decoder.set_transformations(png::Transformations::normalize_to_color8());
        let mut reader = decoder.read_info().map_err(|e| format!("not a readable PNG ({e})"))?;
        let size = reader.output_buffer_size().ok_or_else(|| "PNG too large".to_string())?;
        let mut buf = vec![0; size];
        let info = reader.next_frame(&mut buf).map_err(|e| format!("not a readable PNG ({e})"))?;
        let (w, h) = (info.width as usize, info.height as usize);
        buf.truncate(info.buffer_size());
        let rgb: Vec<u8> = match info.color_type {
            png::ColorType::Rgb => buf,
            png::ColorType::Rgba => buf.chunks_exact(4).flat_map(|p| [p[0], p[1], p[2]]).collect(),
            png::ColorType::Grayscale => buf.iter().flat_map(|&g| [g, g, g]).collect(),
            png::ColorType::GrayscaleAlpha => buf.chunks_exact(2).flat_map(|p| [p[0], p[0], p[0]]).collect(),
            png::ColorType::Indexed => return Err("indexed PNG was not expanded".to_string()),
        };
        if rgb.len() != w * h * 3 {
            return Err("PNG pixel data does not match its size".to_string());
        }
        Ok(Image { width: w, height: h, rgb })
    }

    /// Writes the image as an 8-bit RGB PNG file.
    pub fn write_png(&self, path: &Path) -> Result<(), RenderError> {
        let bytes = self.to_png()?;
        let io = |e: std::io::Error| RenderError::Io { path: path.display().to_string(), message: e.to_string() };
        let mut file = BufWriter::new(std::fs::File::create(path).map_err(io)?);
        file.write_all(&bytes).map_err(io)?;
        file.flush().map_err(io)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_frame_seen_again_takes_the_bytes_stored_for_it_and_a_new_one_is_encoded() {
        let (a, b) = (Image::filled(8, 6, [10, 20, 30]), Image::filled(8, 6, [200, 0, 0]));
        let mut pngs = EpisodePngs::new(ImageCompression::Fast);
        let first = pngs.png(0, &a.sha256(), &a, |_| panic!("nothing is stored yet")).unwrap();
        assert_eq!(first, a.to_png_with(ImageCompression::Fast).unwrap());
        let stored = bytes::Bytes::from_static(&[1, 2, 3]);
        let again = pngs
            .png(1, &a.sha256(), &a, |step| {
                assert_eq!(step, 0, "the step that first showed the frame");
                Some(stored.clone())
            })
            .unwrap();
        assert_eq!(again, stored, "a repeated frame is not encoded again");
        let other = pngs.png(2, &b.sha256(), &b, |_| panic!("b was not seen before")).unwrap();
        assert_eq!(other, b.to_png_with(ImageCompression::Fast).unwrap());
        let small = EpisodePngs::new(ImageCompression::Small).png(0, &b.sha256(), &b, |_| None).unwrap();
        assert_eq!(small, b.to_png_with(ImageCompression::Small).unwrap(), "at the cache's level");
    }
}
