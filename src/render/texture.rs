//! Procedural textures made from a seed (the project ships no image assets), with box-filtered
//! mipmaps and trilinear sampling in deterministic arithmetic.

use crate::seed::{Draws, SeedTree};

/// Texels per metre of the wall and floor textures (the reference's files have 512); the
/// ceiling's 1.5 m repetition has 512 texels.
pub const TEXELS_PER_METRE: usize = 256;

/// A square, tiling RGB texture with its mip chain; sides are powers of two.
#[derive(Clone, Debug)]
pub struct Texture {
    /// Level 0 first; each level halves the size down to 1×1. Texels are `[r, g, b]` in 0..=1.
    levels: Vec<Level>,
    /// How many metres one repetition of the texture spans.
    pub metres: f32,
}

#[derive(Clone, Debug)]
struct Level {
    size: usize,
    texels: Vec<[f32; 3]>,
}

impl Texture {
    fn from_fn(size: usize, metres: f32, mut f: impl FnMut(usize, usize) -> [f32; 3]) -> Self {
        debug_assert!(size.is_power_of_two());
        let mut texels = Vec::with_capacity(size * size);
        for y in 0..size {
            for x in 0..size {
                texels.push(f(x, y));
            }
        }
        let mut levels = vec![Level { size, texels }];
        while let Some(prev) = levels.last().filter(|l| l.size > 1) {
            let half = prev.size / 2;
            let mut texels = Vec::with_capacity(half * half);
            for y in 0..half {
                for x in 0..half {
                    let t = |dx: usize, dy: usize| prev.texels[(2 * y + dy) * prev.size + 2 * x + dx];
                    let (a, b, c, d) = (t(0, 0), t(1, 0), t(0, 1), t(1, 1));
                    texels.push([0, 1, 2].map(|k| ((a[k] + b[k]) + (c[k] + d[k])) * 0.25));
                }
            }
            levels.push(Level { size: half, texels });
        }
        Texture { levels, metres }
    }

    /// Size of level 0 in texels.
    pub fn size(&self) -> usize {
        self.levels[0].size
    }

    /// Bilinear sample, on the mip level nearest to `lod` (log2 of the footprint in level-0
    /// texels), at texture coordinates in repetitions (`u`, `v` wrap); GL's
    /// `LINEAR_MIPMAP_NEAREST`.
    pub fn sample(&self, u: f32, v: f32, lod: f32) -> [f32; 3] {
        let level = ((lod + 0.5).max(0.0) as usize).min(self.levels.len() - 1);
        let l = &self.levels[level];
        let n = l.size as f32;
        let mask = l.size as i32 - 1;
        let x = u * n - 0.5;
        let y = v * n - 0.5;
        let (x0, y0) = (floor_i32(x), floor_i32(y));
        let (fx, fy) = (x - x0 as f32, y - y0 as f32);
        let (xa, xb) = ((x0 & mask) as usize, ((x0 + 1) & mask) as usize);
        let (ya, yb) = ((y0 & mask) as usize * l.size, ((y0 + 1) & mask) as usize * l.size);
        let (p, q, r, s) = (l.texels[ya + xa], l.texels[ya + xb], l.texels[yb + xa], l.texels[yb + xb]);
        let mut out = [0.0; 3];
        for k in 0..3 {
            let top = p[k] + (q[k] - p[k]) * fx;
            let bottom = r[k] + (s[k] - r[k]) * fx;
            out[k] = top + (bottom - top) * fy;
        }
        out
    }
}

/// `floor` as an integer without a libm call (exact for |x| < 2^31).
fn floor_i32(x: f32) -> i32 {
    let i = x as i32;
    if (i as f32) > x { i - 1 } else { i }
}

/// The maze's three textures.
#[derive(Clone, Debug)]
pub struct MazeTextures {
    /// Brick walls; one repetition spans 2 m.
    pub wall: Texture,
    /// Black-and-white floor tiles; 1 m.
    pub floor: Texture,
    /// Concrete ceiling tiles; 1.5 m.
    pub ceiling: Texture,
}

impl MazeTextures {
    /// Generates the textures from a seed tree node (the reference uses one fixed file each).
    pub fn generate(seeds: &SeedTree) -> Self {
        MazeTextures {
            wall: bricks(&mut seeds.child("wall").stream()),
            floor: floor_tiles(&mut seeds.child("floor").stream()),
            ceiling: concrete(&mut seeds.child("ceiling").stream()),
        }
    }
}

/// Per-texel noise in [-amp, amp].
fn noise(rng: &mut impl Draws, amp: f32) -> f32 {
    (rng.random_sample() as f32 * 2.0 - 1.0) * amp
}

fn bricks(rng: &mut impl Draws) -> Texture {
    let size = 2 * TEXELS_PER_METRE;
    let courses = 12;
    let per_row = 6;
    let brick_w = size / per_row;
    let mortar = (TEXELS_PER_METRE / 64).max(1);
    let tints: Vec<f32> = (0..courses * per_row).map(|_| noise(rng, 0.12)).collect();
    Texture::from_fn(size, 2.0, |x, y| {
        let course = y * courses / size;
        let shift = if course % 2 == 1 { brick_w / 2 } else { 0 };
        let xs = (x + shift) % size;
        let brick = xs * per_row / size;
        let in_mortar = y - course * size / courses < mortar || xs - brick * size / per_row < mortar;
        let n = noise(rng, 0.05);
        if in_mortar {
            let g = 0.62 + n;
            [g, g, g * 0.97]
        } else {
            let t = tints[course * per_row + brick] + n;
            [0.58 + t, 0.27 + t * 0.6, 0.20 + t * 0.5]
        }
    })
}

fn floor_tiles(rng: &mut impl Draws) -> Texture {
    let size = TEXELS_PER_METRE;
    let cell = size / 2;
    let grout = (TEXELS_PER_METRE / 128).max(1);
    Texture::from_fn(size, 1.0, |x, y| {
        let n = noise(rng, 0.03);
        if x % cell < grout || y % cell < grout {
            let g = 0.45 + n;
            return [g, g, g];
        }
        let white = ((x / cell) + (y / cell)).is_multiple_of(2);
        let g = if white { 0.88 } else { 0.10 } + n;
        [g, g, g]
    })
}

fn concrete(rng: &mut impl Draws) -> Texture {
    let size = 2 * TEXELS_PER_METRE;
    let cell = size / 2;
    let seam = (TEXELS_PER_METRE / 96).max(1);
    let blotches: Vec<f32> = (0..64).map(|_| noise(rng, 0.04)).collect();
    Texture::from_fn(size, 1.5, |x, y| {
        let n = noise(rng, 0.05) + blotches[(y * 8 / size) * 8 + x * 8 / size];
        if x % cell < seam || y % cell < seam {
            let g = 0.42 + n;
            return [g, g, g];
        }
        let g = 0.66 + n;
        [g, g * 0.99, g * 0.96]
    })
}
