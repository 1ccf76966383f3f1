//! Procedural textures made from a seed (the project ships no image assets), with box-filtered
//! mipmaps and trilinear sampling in deterministic arithmetic.

use std::path::Path;

#[cfg(target_arch = "x86_64")]
use std::arch::x86_64::{
    __m256, _mm256_add_ps, _mm256_cvtepi32_ps, _mm256_cvttps_epi32, _mm256_max_ps, _mm256_min_ps, _mm256_mul_ps,
    _mm256_set_m128, _mm256_set1_epi32, _mm256_set1_ps, _mm256_setzero_ps, _mm256_srlv_epi32, _mm256_sub_ps,
};

#[cfg(target_arch = "x86_64")]
use wide::bytemuck::cast;
use wide::{f32x4, i32x4};

use super::{Image, RenderError};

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
    /// `size` as a float.
    n: f32,
    /// RGB8 values (as GL stores an `RGBA8` texture and its mipmaps) and an unused fourth lane,
    /// held as floats so a texel is one aligned load.
    texels: Vec<f32x4>,
    /// Index steps of one texel along u and along v: `(1, size)` row-major, `(size, 1)`
    /// column-major (for walls, which are sampled down columns).
    step_u: usize,
    step_v: usize,
    wrap: Wrap,
}

/// How a texture's texels are laid out in memory, for the direction it is read in most.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Layout {
    /// Rows contiguous: floors and ceilings.
    RowMajor,
    /// Columns contiguous: walls, sampled down screen columns.
    ColumnMajor,
}

impl Level {
    fn new(size: usize, layout: Layout, mut texel: impl FnMut(usize, usize) -> [u8; 4]) -> Level {
        let (step_u, step_v) = match layout {
            Layout::RowMajor => (1, size),
            Layout::ColumnMajor => (size, 1),
        };
        let mut texels = vec![f32x4::ZERO; size * size];
        for y in 0..size {
            for x in 0..size {
                texels[x * step_u + y * step_v] = wide4(texel(x, y));
            }
        }
        Level { size, n: size as f32, texels, step_u, step_v, wrap: Wrap::new(size) }
    }

    /// The bilinear blend of texels `x0, x0 + 1` (wrapped) across, weight `fx` on the second,
    /// and rows `y0, y0 + 1` down, weight `fy`: the arithmetic of [`ColumnSampler::sample`].
    #[inline(always)]
    fn bilinear(&self, x0: i32, fx: f32, y0: i32, fy: f32) -> f32x4 {
        let [p, q, p2, q2] = self.corners(x0, y0);
        let fx = f32x4::splat(fx);
        let top = p + (q - p) * fx;
        let bottom = p2 + (q2 - p2) * fx;
        top + (bottom - top) * f32x4::splat(fy)
    }

    /// The four texels a bilinear sample from texel (x0, y0) blends (wrapped): (x0, y0),
    /// (x0 + 1, y0), (x0, y0 + 1), (x0 + 1, y0 + 1).
    #[inline(always)]
    fn corners(&self, x0: i32, y0: i32) -> [f32x4; 4] {
        let wrap = self.wrap;
        let (xa, xb) = (wrap.index(x0) * self.step_u, wrap.index(x0 + 1) * self.step_u);
        let (ya, yb) = (wrap.index(y0) * self.step_v, wrap.index(y0 + 1) * self.step_v);
        let t = &self.texels;
        [t[ya + xa], t[ya + xb], t[yb + xa], t[yb + xb]]
    }

    fn at(&self, x: usize, y: usize) -> [u8; 4] {
        self.texels[x * self.step_u + y * self.step_v].to_array().map(|v| v as u8)
    }
}

impl Texture {
    /// A texture of `size²` texels (a power of two) from `f(x, y)` in 0..=1, with its mip chain
    /// (each level the mean of 2×2 texels of the one above, as `glGenerateMipmap` box-filters).
    fn from_fn(size: usize, metres: f32, layout: Layout, mut f: impl FnMut(usize, usize) -> [f32; 3]) -> Self {
        let byte = |v: f32| (v * 255.0 + 0.5).clamp(0.0, 255.0) as u8;
        let mut levels = vec![Level::new(size, layout, |x, y| {
            let [r, g, b] = f(x, y);
            [byte(r), byte(g), byte(b), 0]
        })];
        while let Some(prev) = levels.last().filter(|l| l.size > 1) {
            let next = Level::new((prev.size / 2).max(1), layout, |x, y| {
                let t = |dx: usize, dy: usize| prev.at(2 * x + dx, 2 * y + dy);
                let (a, b, c, d) = (t(0, 0), t(1, 0), t(0, 1), t(1, 1));
                // The rounded mean of four bytes, in integers.
                [0, 1, 2, 3]
                    .map(|k| ((u16::from(a[k]) + u16::from(b[k]) + u16::from(c[k]) + u16::from(d[k]) + 2) / 4) as u8)
            });
            levels.push(next);
        }
        Texture { levels, metres }
    }

    /// Size of level 0 in texels.
    pub fn size(&self) -> usize {
        self.levels[0].size
    }

    /// Level-0 texels per metre of surface.
    pub fn texels_per_metre(&self) -> f32 {
        self.size() as f32 / self.metres
    }

    /// The mean colour of level 0 (the last mip level), in 0..=1.
    pub fn mean(&self) -> [f32; 3] {
        let t = self.levels[self.levels.len() - 1].texels[0].to_array();
        [0, 1, 2].map(|k| t[k] / 255.0)
    }

    /// The mip level nearest to `lod` (log2 of the footprint in level-0 texels).
    fn level(&self, lod: f32) -> &Level {
        &self.levels[((lod + 0.5).max(0.0) as usize).min(self.levels.len() - 1)]
    }

    /// Bilinear sample on the mip level nearest to `lod`, at texture coordinates in repetitions
    /// (`u` along texel columns, `v` along rows; both wrap): GL's `LINEAR_MIPMAP_NEAREST`.
    /// Channels are in 0..=255 (the fourth is 0).
    pub fn sample(&self, u: f32, v: f32, lod: f32) -> f32x4 {
        self.column(u, lod).sample(v)
    }

    /// [`Texture::sample`] at four points: the coordinates in vectors, each lane on its own mip
    /// level (the same arithmetic in each lane, so the same results).
    #[inline(always)]
    pub fn sample4(&self, u: f32x4, v: f32x4, lod: f32x4) -> [f32x4; 4] {
        let last = f32x4::splat((self.levels.len() - 1) as f32);
        // `max` gives 0 for NaN, as the scalar cast does, and clamping before the truncation
        // keeps infinities in range, as the scalar cast's saturation does.
        let index = (lod + f32x4::splat(0.5)).max(f32x4::ZERO).fast_min(last).fast_trunc_int().to_array();
        let level = |l: usize| &self.levels[index[l] as usize];
        let levels = [level(0), level(1), level(2), level(3)];
        let n = f32x4::new([levels[0].n, levels[1].n, levels[2].n, levels[3].n]);
        let half = f32x4::splat(0.5);
        let (x, y) = (u * n - half, v * n - half);
        let (x0, y0) = (floor4(x), floor4(y));
        let (fx, fy) = ((x - x0.round_float()).to_array(), (y - y0.round_float()).to_array());
        let (x0, y0) = (x0.to_array(), y0.to_array());
        [
            levels[0].bilinear(x0[0], fx[0], y0[0], fy[0]),
            levels[1].bilinear(x0[1], fx[1], y0[1], fy[1]),
            levels[2].bilinear(x0[2], fx[2], y0[2], fy[2]),
            levels[3].bilinear(x0[3], fx[3], y0[3], fy[3]),
        ]
    }

    /// [`Texture::sample4`] at eight points, with AVX2 (the same arithmetic in each lane:
    /// `src/render/avx2.rs`).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    pub(super) fn sample8(&self, u: __m256, v: __m256, lod: __m256) -> [f32x4; 8] {
        let half = _mm256_set1_ps(0.5);
        let last = _mm256_set1_ps((self.levels.len() - 1) as f32);
        // As in `sample4`: 0 for NaN, clamped before the truncation.
        let index =
            _mm256_cvttps_epi32(_mm256_min_ps(_mm256_max_ps(_mm256_add_ps(lod, half), _mm256_setzero_ps()), last));
        // Level i is `size >> i` texels across (each level halves the one above, down to 1).
        let n = _mm256_cvtepi32_ps(_mm256_srlv_epi32(_mm256_set1_epi32(self.levels[0].size as i32), index));
        let (x, y) = (_mm256_sub_ps(_mm256_mul_ps(u, n), half), _mm256_sub_ps(_mm256_mul_ps(v, n), half));
        let (x0, y0) = (super::avx2::floor8(x), super::avx2::floor8(y));
        let (fx, fy) = (_mm256_sub_ps(x, _mm256_cvtepi32_ps(x0)), _mm256_sub_ps(y, _mm256_cvtepi32_ps(y0)));
        let (index, x0, y0): ([i32; 8], [i32; 8], [i32; 8]) = (cast(index), cast(x0), cast(y0));
        let corners = |l: usize| self.levels[index[l] as usize].corners(x0[l], y0[l]);
        let mut out = [f32x4::ZERO; 8];
        for (pair, two) in out.chunks_exact_mut(2).enumerate() {
            let (a, b) = (corners(2 * pair), corners(2 * pair + 1));
            let [p, q, p2, q2] = [0, 1, 2, 3].map(|i| _mm256_set_m128(cast(b[i]), cast(a[i])));
            let (fx, fy) = (super::avx2::pair_lanes(fx, pair), super::avx2::pair_lanes(fy, pair));
            let top = _mm256_add_ps(p, _mm256_mul_ps(_mm256_sub_ps(q, p), fx));
            let bottom = _mm256_add_ps(p2, _mm256_mul_ps(_mm256_sub_ps(q2, p2), fx));
            let px: [f32x4; 2] = cast(_mm256_add_ps(top, _mm256_mul_ps(_mm256_sub_ps(bottom, top), fy)));
            two.copy_from_slice(&px);
        }
        out
    }

    /// A sampler for many `v` at one `u` and footprint: the same texels and arithmetic as
    /// [`Texture::sample`], with the column's work done once.
    pub fn column(&self, u: f32, lod: f32) -> ColumnSampler<'_> {
        let level = self.level(lod);
        let (n, wrap) = (level.n, level.wrap);
        let x = u * n - 0.5;
        let x0 = floor_i32(x);
        ColumnSampler {
            a: &level.texels[wrap.index(x0) * level.step_u..],
            b: &level.texels[wrap.index(x0 + 1) * level.step_u..],
            step: level.step_v,
            n,
            wrap,
            fx: f32x4::splat(x - x0 as f32),
        }
    }
}

/// Bilinear samples down one texture column (see [`Texture::column`]).
pub struct ColumnSampler<'a> {
    /// The level's texels from each of the two texel columns on, the index step of one texel
    /// row, and the weight of the second column.
    a: &'a [f32x4],
    b: &'a [f32x4],
    step: usize,
    n: f32,
    wrap: Wrap,
    fx: f32x4,
}

impl ColumnSampler<'_> {
    /// The bilinear sample at `v` (in repetitions; wraps).
    #[inline(always)]
    pub fn sample(&self, v: f32) -> f32x4 {
        let y = v * self.n - 0.5;
        let y0 = floor_i32(y);
        self.blend(y0, y - y0 as f32)
    }

    /// The texel row a sample at `v` starts from (its top row; the sample also reads the next).
    #[inline(always)]
    fn first_row(&self, v: f32) -> i32 {
        floor_i32(v * self.n - 0.5)
    }

    /// Blends, once each, every texel row that samples at `v` between `v0` and `v1` (either
    /// order) read, into `rows`.
    pub fn blend_rows(&self, v0: f32, v1: f32, rows: &mut BlendedRows) {
        let (a, b) = (self.first_row(v0), self.first_row(v1));
        rows.first = a.min(b);
        rows.rows.clear();
        // In runs that do not wrap: contiguous texels where rows are adjacent in memory.
        let (mut r, last) = (rows.first, a.max(b) + 1);
        while r <= last {
            let i = self.wrap.index(r);
            let len = ((last - r) as usize + 1).min(self.wrap.size as usize - i);
            let blend = |(&p, &q): (&f32x4, &f32x4)| p + (q - p) * self.fx;
            if self.step == 1 {
                rows.rows.extend(self.a[i..i + len].iter().zip(&self.b[i..i + len]).map(blend));
            } else {
                let (a, b) = (self.a[i * self.step..].iter(), self.b[i * self.step..].iter());
                rows.rows.extend(a.step_by(self.step).zip(b.step_by(self.step)).take(len).map(blend));
            }
            r += len as i32;
        }
        rows.pairs.clear();
        rows.pairs.extend(rows.rows.windows(2).map(|w| [w[0], w[1] - w[0]]));
    }

    /// Four samples at once, for the `v` of four pixels, from texel rows blended by
    /// [`ColumnSampler::blend_rows`] (read directly where a sample needs one outside them): the
    /// same arithmetic as [`ColumnSampler::sample`] in each lane, so the same results.
    #[inline(always)]
    pub fn sample4(&self, v: f32x4, rows: &BlendedRows) -> [f32x4; 4] {
        let y = v * f32x4::splat(self.n) - f32x4::splat(0.5);
        let y0 = floor4(y);
        let fy = (y - y0.round_float()).to_array();
        let y0 = y0.to_array();
        [
            self.blend_from(y0[0], fy[0], rows),
            self.blend_from(y0[1], fy[1], rows),
            self.blend_from(y0[2], fy[2], rows),
            self.blend_from(y0[3], fy[3], rows),
        ]
    }

    /// [`ColumnSampler::blend`] with the texel rows taken from `rows` where it has them.
    #[inline(always)]
    fn blend_from(&self, y0: i32, fy: f32, rows: &BlendedRows) -> f32x4 {
        let [top, step] = self.pair(y0, rows);
        top + step * f32x4::splat(fy)
    }

    /// Texel row `y0` and its difference to the next (a sample between them is
    /// `top + step · fy`), from `rows` where it has them.
    #[inline(always)]
    pub(super) fn pair(&self, y0: i32, rows: &BlendedRows) -> [f32x4; 2] {
        let i = y0.wrapping_sub(rows.first) as u32 as usize;
        match rows.pairs.get(i) {
            Some(&pair) => pair,
            None => {
                let top = self.row(y0);
                [top, self.row(y0 + 1) - top]
            }
        }
    }

    /// The level's size in texels (as a float): `v` in repetitions is texel row `v · n − 0.5`.
    pub(super) fn texels(&self) -> f32 {
        self.n
    }

    /// Texel rows `y0` and `y0 + 1` (wrapped), each blended across the two texel columns, then
    /// blended with weight `fy` on the second.
    #[inline(always)]
    fn blend(&self, y0: i32, fy: f32) -> f32x4 {
        let (top, bottom) = (self.row(y0), self.row(y0 + 1));
        top + (bottom - top) * f32x4::splat(fy)
    }

    /// Texel row `r` (wrapped) blended across the column's two texel columns.
    #[inline(always)]
    fn row(&self, r: i32) -> f32x4 {
        let at = self.wrap.index(r) * self.step;
        let (p, q) = (self.a[at], self.b[at]);
        p + (q - p) * self.fx
    }
}

/// Texel rows of one texture column, blended across its two texel columns (see
/// [`ColumnSampler::blend_rows`]); reused from strip to strip.
#[derive(Clone, Debug, Default)]
pub struct BlendedRows {
    first: i32,
    rows: Vec<f32x4>,
    /// Per row from `first`: the row and the difference to the next (`bottom - top` of a sample
    /// between them, computed once).
    pairs: Vec<[f32x4; 2]>,
}

/// Texel index wrapping (GL's `REPEAT`): a mask for power-of-two sizes, a remainder otherwise.
#[derive(Clone, Copy, Debug)]
struct Wrap {
    size: i32,
    mask: Option<i32>,
}

impl Wrap {
    fn new(size: usize) -> Wrap {
        Wrap { size: size as i32, mask: size.is_power_of_two().then_some(size as i32 - 1) }
    }

    #[inline(always)]
    fn index(self, i: i32) -> usize {
        match self.mask {
            Some(m) => (i & m) as usize,
            None => i.rem_euclid(self.size) as usize,
        }
    }
}

/// A texel's bytes as four floats.
#[inline]
fn wide4(t: [u8; 4]) -> f32x4 {
    f32x4::new(t.map(f32::from))
}

/// [`floor_i32`] in four lanes, for every input (`trunc_int` saturates and takes NaN to 0, as
/// `as i32` does).
#[inline(always)]
fn floor4(x: f32x4) -> i32x4 {
    let i = x.trunc_int();
    // One less where truncation went up (negative non-integers).
    i - i.round_float().simd_gt(x).select(i32x4::splat(1), i32x4::ZERO)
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

/// Miniworld's texture files for the maze: walls, floor, ceiling (`Maze` uses `brick_wall`; the
/// room defaults give `floor_tiles_bw` and `concrete_tiles`).
pub const MINIWORLD_TEXTURES: [&str; 3] = ["brick_wall_1.png", "floor_tiles_bw_1.png", "concrete_tiles_1.png"];

/// Miniworld's texel density (`TEX_DENSITY`): a texture of `n` texels spans `n / 512` metres.
pub const MINIWORLD_TEXELS_PER_METRE: usize = 512;

impl Texture {
    /// A texture from an image file as GL uploads it through pyglet: the file's bottom row is
    /// texture row 0; one repetition spans `width / 512` metres (Miniworld's `TEX_DENSITY`).
    pub fn from_image(img: &Image, layout: Layout) -> Texture {
        let size = img.width;
        Texture::from_fn(size, (size as f64 / MINIWORLD_TEXELS_PER_METRE as f64) as f32, layout, |x, y| {
            let p = img.pixel(x, size - 1 - y);
            p.map(|c| f32::from(c) / 255.0)
        })
    }
}

impl MazeTextures {
    /// Loads Miniworld's own textures ([`MINIWORLD_TEXTURES`]) from `dir`, for example an
    /// installed `miniworld` package's `textures/` folder (they are not shipped with `vsn`).
    pub fn load_miniworld(dir: &Path) -> Result<Self, RenderError> {
        let load = |name: &str, layout| {
            let path = dir.join(name);
            if !path.is_file() {
                return Err(RenderError::Read {
                    path: path.display().to_string(),
                    message: format!(
                        "no such texture (a Miniworld textures folder holds {})",
                        MINIWORLD_TEXTURES.join(", ")
                    ),
                });
            }
            let img = Image::read_png(&path)?;
            if img.width != img.height || img.width == 0 {
                return Err(RenderError::Read {
                    path: path.display().to_string(),
                    message: format!("texture is {}x{} (accepted: square)", img.width, img.height),
                });
            }
            Ok(Texture::from_image(&img, layout))
        };
        Ok(MazeTextures {
            wall: load(MINIWORLD_TEXTURES[0], Layout::ColumnMajor)?,
            floor: load(MINIWORLD_TEXTURES[1], Layout::RowMajor)?,
            ceiling: load(MINIWORLD_TEXTURES[2], Layout::RowMajor)?,
        })
    }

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

/// Miniworld's `brick_wall` in statistics: 24 courses and 8 bricks per course in 2 m, thin
/// mortar, dark red-brown bricks with per-brick tints (measured means: brick (122, 89, 75),
/// mortar (145, 136, 124)).
fn bricks(rng: &mut impl Draws) -> Texture {
    let size = 2 * TEXELS_PER_METRE;
    let courses = 24;
    let per_row = 8;
    let brick_w = size / per_row;
    let mortar = (size / 170).max(1);
    let tints: Vec<f32> = (0..courses * per_row).map(|_| noise(rng, 0.06)).collect();
    Texture::from_fn(size, 2.0, Layout::ColumnMajor, |x, y| {
        let course = y * courses / size;
        let shift = if course % 2 == 1 { brick_w / 2 } else { 0 };
        let xs = (x + shift) % size;
        let brick = xs * per_row / size;
        let in_mortar = y * courses - course * size < mortar * courses || xs - brick * size / per_row < mortar;
        let n = noise(rng, 0.04);
        if in_mortar {
            let g = n * 0.7;
            [0.567 + g, 0.534 + g, 0.486 + g]
        } else {
            let t = tints[course * per_row + brick] + n;
            [0.478 + t, 0.349 + t * 0.8, 0.295 + t * 0.7]
        }
    })
}

/// Miniworld's `floor_tiles_bw`: a 4 × 4 black-and-white chequer per metre (white 220, black 51).
fn floor_tiles(rng: &mut impl Draws) -> Texture {
    let size = TEXELS_PER_METRE;
    let cell = size / 4;
    let grout = (TEXELS_PER_METRE / 128).max(1);
    Texture::from_fn(size, 1.0, Layout::RowMajor, |x, y| {
        let n = noise(rng, 0.03);
        if x % cell < grout || y % cell < grout {
            let g = 0.55 + n;
            return [g, g, g];
        }
        let white = ((x / cell) + (y / cell)).is_multiple_of(2);
        let g = if white { 0.86 } else { 0.20 } + n;
        [g, g, g]
    })
}

/// Miniworld's `concrete_tiles`: 3 × 3 grey tiles of 0.5 m with dark seams (mean 161).
fn concrete(rng: &mut impl Draws) -> Texture {
    let size = 2 * TEXELS_PER_METRE;
    let seam = (TEXELS_PER_METRE / 128).max(1);
    let blotches: Vec<f32> = (0..64).map(|_| noise(rng, 0.03)).collect();
    Texture::from_fn(size, 1.5, Layout::RowMajor, |x, y| {
        let n = noise(rng, 0.03) + blotches[(y * 8 / size) * 8 + x * 8 / size];
        if (x * 3) % size < seam * 3 || (y * 3) % size < seam * 3 {
            let g = 0.45 + n;
            return [g, g, g];
        }
        let g = 0.635 + n;
        [g, g, g * 1.003]
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Values where a vector path could part from the scalar one: NaN, infinities, the i32
    /// range's edges, negative fractions, integers.
    const AWKWARD: [f32; 16] = [
        f32::NAN,
        f32::INFINITY,
        f32::NEG_INFINITY,
        3.0e9,
        -3.0e9,
        2_147_483_648.0,
        -2_147_483_648.0,
        -0.5,
        -1.0,
        -0.0,
        0.0,
        0.49999997,
        1.5,
        -7.25,
        1e-30,
        255.49998,
    ];

    #[test]
    fn floor4_is_floor_i32_in_every_lane() {
        for chunk in AWKWARD.chunks(4) {
            let lanes: [f32; 4] = chunk.try_into().unwrap();
            assert_eq!(floor4(f32x4::new(lanes)).to_array(), lanes.map(floor_i32), "{lanes:?}");
        }
    }

    #[test]
    fn four_samples_are_four_single_samples() {
        let textures = MazeTextures::generate(&SeedTree::new(0).child("textures"));
        let coords = |k: f32| [k * 0.37 - 3.1, k * 1.91 + 0.2, k * 0.11 - 0.45, k * 7.3];
        for texture in [&textures.wall, &textures.floor, &textures.ceiling] {
            for k in 0..66 {
                let (u, v) = (coords(k as f32), coords(k as f32 + 0.5));
                let lod = match k {
                    64 => [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, 3.0e9],
                    65 => [-0.5, 0.5, 1e30, -1e30],
                    _ => coords(k as f32 * 0.1 - 1.0),
                };
                let four = texture.sample4(f32x4::new(u), f32x4::new(v), f32x4::new(lod));
                for l in 0..4 {
                    assert_eq!(four[l].to_array(), texture.sample(u[l], v[l], lod[l]).to_array());
                }
                let column = texture.column(u[0], lod[0]);
                let mut rows = BlendedRows::default();
                column.blend_rows(v[1], v[2], &mut rows);
                let four = column.sample4(f32x4::new(v), &rows);
                for l in 0..4 {
                    assert_eq!(four[l].to_array(), column.sample(v[l]).to_array());
                }
            }
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn eight_samples_are_eight_single_samples() {
        if !std::arch::is_x86_feature_detected!("avx2") {
            eprintln!("no AVX2 on this CPU: Texture::sample8 is never called here");
            return;
        }
        let textures = MazeTextures::generate(&SeedTree::new(0).child("textures"));
        // Coordinates across many repetitions, both signs; levels from below 0 to past the last.
        let coords = |k: f32| std::array::from_fn::<f32, 8, _>(|l| (k + l as f32) * 0.73 - 9.1 * (l % 3) as f32);
        let mut lods = vec![[f32::NAN, -1.0, 0.49, 0.5, 30.0, f32::INFINITY, f32::NEG_INFINITY, 2.5]];
        lods.extend((0..64).map(|k| coords(k as f32 * 0.05 - 1.0)));
        for texture in [&textures.wall, &textures.floor, &textures.ceiling] {
            for (k, lod) in lods.iter().enumerate() {
                let (u, v) = (coords(k as f32 * 1.3), coords(k as f32 * 0.7 + 0.25));
                // SAFETY: the CPU has AVX2 (checked above).
                let eight = unsafe { texture.sample8(cast(u), cast(v), cast(*lod)) };
                for l in 0..8 {
                    assert_eq!(eight[l].to_array(), texture.sample(u[l], v[l], lod[l]).to_array(), "{lod:?}");
                }
            }
        }
    }
}
