//! What a policy sees of an observation ([`Features`], by name): `pool:COLSxROWS`, a cheap,
//! exact encoding for learning on a CPU — the frame's RGB averaged over a grid of cells
//! (`pool:8x6` on an 80x60 frame is 10x10-pixel cells, 144 values; integer sums and one
//! division per value, so every machine gets the same bits; the red box stays visible as
//! reddish cells, which is what a maze policy needs first) — or `encoder:MODEL`, a frozen ONNX
//! encoder's embedding after the CLIP preprocessing (an exported CLIP RN50, as the paper, or
//! `builtin:tiny`).

use rayon::prelude::*;

use super::{BUILTIN_NAME, BatchEncoder, Encoder, EncoderError, EncoderOptions};
use crate::render::Image;

/// A policy's observation features.
pub enum Features {
    /// Average-pooled pixels.
    Pooled(PooledPixels),
    /// A frozen encoder's embedding.
    Encoder {
        /// The model: a file, or `builtin:tiny`.
        model: String,
        /// Its sessions.
        encoder: Box<BatchEncoder>,
    },
}

impl std::fmt::Debug for Features {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.name())
    }
}

/// The names [`Features::open`] accepts.
pub const FEATURES_ACCEPTED: &str = "pool:COLSxROWS (1 to 64 each), encoder:MODEL.onnx or encoder:builtin:tiny";

impl Features {
    /// Opens the features named `name` for frames of `size` (`encoder:` models get one session
    /// per worker thread; the embeddings do not depend on how many).
    pub fn open(name: &str, size: (usize, usize)) -> Result<Self, EncoderError> {
        if let Some(pool) = PooledPixels::parse(name) {
            return Ok(Features::Pooled(pool));
        }
        let Some(model) = name.strip_prefix("encoder:") else {
            return Err(EncoderError::Runtime(format!("unknown features '{name}' (accepted: {FEATURES_ACCEPTED})")));
        };
        let options = EncoderOptions::default();
        let make = || {
            if model == BUILTIN_NAME {
                Encoder::builtin(options)
            } else {
                Encoder::load(std::path::Path::new(model), options)
            }
        };
        let encoder = BatchEncoder::new(make, rayon::current_num_threads(), size)?;
        Ok(Features::Encoder { model: model.to_string(), encoder: Box::new(encoder) })
    }

    /// Its name, as [`Features::open`] reads it.
    pub fn name(&self) -> String {
        match self {
            Features::Pooled(p) => p.name(),
            Features::Encoder { model, .. } => format!("encoder:{model}"),
        }
    }

    /// Values per frame.
    pub fn dim(&self) -> usize {
        match self {
            Features::Pooled(p) => p.dim(),
            Features::Encoder { encoder, .. } => encoder.dim(),
        }
    }

    /// The features of every frame, in order (in parallel; each depends only on its frame).
    pub fn encode_all(&self, frames: &[&Image]) -> Result<Vec<Vec<f32>>, EncoderError> {
        match self {
            Features::Pooled(p) => Ok(frames.par_iter().map(|f| p.encode(f)).collect()),
            Features::Encoder { encoder, .. } => encoder.embed(frames),
        }
    }
}

/// Average-pooled RGB features.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PooledPixels {
    /// Cells across.
    pub cols: usize,
    /// Cells down.
    pub rows: usize,
}

impl PooledPixels {
    /// Parses `pool:COLSxROWS` (1 to 64 cells each way).
    pub fn parse(name: &str) -> Option<Self> {
        let (c, r) = name.strip_prefix("pool:")?.split_once('x')?;
        let (cols, rows): (usize, usize) = (c.parse().ok()?, r.parse().ok()?);
        ((1..=64).contains(&cols) && (1..=64).contains(&rows)).then_some(PooledPixels { cols, rows })
    }

    /// The name it parses from.
    pub fn name(&self) -> String {
        format!("pool:{}x{}", self.cols, self.rows)
    }

    /// Features per frame.
    pub fn dim(&self) -> usize {
        self.cols * self.rows * 3
    }

    /// The features of `frame` (which must be at least `cols × rows` pixels), cell by cell in
    /// row-major order, R, G, B per cell, each the cell's mean in 0..1. Cell `(i, j)` covers
    /// columns `i·W/cols .. (i+1)·W/cols` and rows `j·H/rows .. (j+1)·H/rows`.
    pub fn encode(&self, frame: &Image) -> Vec<f32> {
        let mut out = Vec::with_capacity(self.dim());
        for j in 0..self.rows {
            let (y0, y1) = (j * frame.height / self.rows, (j + 1) * frame.height / self.rows);
            for i in 0..self.cols {
                let (x0, x1) = (i * frame.width / self.cols, (i + 1) * frame.width / self.cols);
                let mut sum = [0u64; 3];
                for y in y0..y1 {
                    for x in x0..x1 {
                        let p = frame.pixel(x, y);
                        for c in 0..3 {
                            sum[c] += u64::from(p[c]);
                        }
                    }
                }
                let n = ((y1 - y0) * (x1 - x0)).max(1) as f64 * 255.0;
                out.extend(sum.iter().map(|&s| (s as f64 / n) as f32));
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pooling_averages_each_cell_exactly() {
        let mut img = Image::filled(4, 2, [0, 0, 0]);
        // Left half red (255, 0, 0), right half grey (51, 102, 153).
        for y in 0..2 {
            for x in 0..4 {
                let rgb = if x < 2 { [255, 0, 0] } else { [51, 102, 153] };
                img.rgb[(y * 4 + x) * 3..(y * 4 + x) * 3 + 3].copy_from_slice(&rgb);
            }
        }
        let pool = PooledPixels::parse("pool:2x1").unwrap();
        assert_eq!(pool.dim(), 6);
        assert_eq!(pool.encode(&img), vec![1.0, 0.0, 0.0, 0.2, 0.4, 0.6]);
        assert_eq!(PooledPixels::parse("pool:0x3"), None);
        assert_eq!(PooledPixels::parse("pool:8x6").unwrap().name(), "pool:8x6");
    }
}
