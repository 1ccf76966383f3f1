//! A cheap, exact observation encoding for learning on a CPU: the frame's RGB averaged over a
//! grid of cells (`pool:COLSxROWS`, e.g. `pool:8x6` on an 80x60 frame is 10x10-pixel cells,
//! 144 values). Integer sums and one division per value, so every machine gets the same bits;
//! the red box stays visible as reddish cells, which is what a maze policy needs first.

use crate::render::Image;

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
