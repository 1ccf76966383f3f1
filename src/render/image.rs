//! RGB8 images: what the renderer produces, hashes and writes as PNG.

use std::io::{BufWriter, Write};
use std::path::Path;

use sha2::{Digest, Sha256};

use super::RenderError;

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

    /// Encodes the image as an 8-bit RGB PNG.
    pub fn to_png(&self) -> Result<Vec<u8>, RenderError> {
        let mut out = Vec::new();
        let err = |e: png::EncodingError| RenderError::Io { path: "(memory)".to_string(), message: e.to_string() };
        let mut encoder = png::Encoder::new(&mut out, self.width as u32, self.height as u32);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder.write_header().map_err(err)?;
        writer.write_image_data(&self.rgb).map_err(err)?;
        writer.finish().map_err(err)?;
        Ok(out)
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
