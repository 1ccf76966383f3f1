//! The reference's CLIP preprocessing, reproduced exactly: Pillow's bicubic resize of the
//! short side to 224 (its fixed-point 8-bit resampler), centre crop to 224×224, `/ 255`, and
//! CLIP's mean/std normalisation, all in float32 — torchvision's `Resize(224, BICUBIC)`,
//! `CenterCrop(224)`, `ToTensor`, `Normalize` on a PIL image.

use crate::render::Image;

/// CLIP's per-channel mean (the published digits, rounded to f32 as numpy's float32 does).
#[allow(clippy::excessive_precision)]
pub const CLIP_MEAN: [f32; 3] = [0.481_454_66, 0.457_827_5, 0.408_210_73];
/// CLIP's per-channel standard deviation (the published digits, rounded to f32).
#[allow(clippy::excessive_precision)]
pub const CLIP_STD: [f32; 3] = [0.268_629_54, 0.261_302_58, 0.275_777_11];
/// Side of the encoder's square input.
pub const INPUT_SIDE: usize = 224;

/// Pillow's fixed-point precision for 8-bit resampling.
const PRECISION_BITS: u32 = 32 - 8 - 2;

/// Pillow's bicubic kernel (a = −0.5).
fn bicubic(x: f64) -> f64 {
    let a = -0.5;
    let x = x.abs();
    if x < 1.0 {
        ((a + 2.0) * x - (a + 3.0)) * x * x + 1.0
    } else if x < 2.0 {
        (((x - 5.0) * x + 8.0) * x - 4.0) * a
    } else {
        0.0
    }
}

/// Pillow's `precompute_coeffs` + `normalize_coeffs_8bpc`: per output index, the first input
/// index and fixed-point weights.
fn coefficients(in_size: usize, out_size: usize) -> Vec<(usize, Vec<i32>)> {
    let scale = in_size as f64 / out_size as f64;
    let filterscale = scale.max(1.0);
    let support = 2.0 * filterscale;
    let ss = 1.0 / filterscale;
    (0..out_size)
        .map(|xx| {
            let center = (xx as f64 + 0.5) * scale;
            let xmin = ((center - support + 0.5) as i64).max(0) as usize;
            let xmax = ((center + support + 0.5) as i64).min(in_size as i64) as usize;
            let weights: Vec<f64> = (xmin..xmax).map(|x| bicubic((x as f64 - center + 0.5) * ss)).collect();
            let total: f64 = weights.iter().sum();
            let fixed = weights
                .iter()
                .map(|&w| {
                    let w = if total != 0.0 { w / total } else { w };
                    let scaled = w * f64::from(1u32 << PRECISION_BITS);
                    if w < 0.0 { (-0.5 + scaled) as i32 } else { (0.5 + scaled) as i32 }
                })
                .collect();
            (xmin, fixed)
        })
        .collect()
}

fn clip8(v: i32) -> u8 {
    (v >> PRECISION_BITS).clamp(0, 255) as u8
}

/// One resampling pass along an axis: per output index, the first input index and the
/// fixed-point weights (`taps` per output, zero-padded), or `None` when the size is unchanged
/// (Pillow skips that pass).
#[derive(Clone, Debug)]
struct Pass {
    first: Vec<usize>,
    weights: Vec<i32>,
    taps: usize,
}

impl Pass {
    /// The pass from `in_size` to `out_size`, keeping only outputs `keep` (the crop).
    fn new(in_size: usize, out_size: usize, keep: std::ops::Range<usize>) -> Option<Pass> {
        if in_size == out_size {
            return None;
        }
        let coeffs = &coefficients(in_size, out_size)[keep];
        let taps = coeffs.iter().map(|(_, w)| w.len()).max().unwrap_or(0);
        let mut weights = Vec::with_capacity(coeffs.len() * taps);
        for (_, w) in coeffs {
            weights.extend_from_slice(w);
            weights.resize(weights.len() + taps - w.len(), 0);
        }
        Some(Pass { first: coeffs.iter().map(|(f, _)| *f).collect(), weights, taps })
    }

    fn weights(&self, i: usize) -> &[i32] {
        &self.weights[i * self.taps..(i + 1) * self.taps]
    }
}

/// The preprocessing of one input size, planned once: Pillow's two bicubic passes computed
/// only for the pixels the centre crop keeps, in Pillow's 32-bit fixed point, then a per-channel
/// table from the byte to its normalised float. Bit-identical to [`resize_and_crop`] followed
/// by the normalisation of [`clip_preprocess`].
#[derive(Clone, Debug)]
pub struct ClipPreprocessor {
    width: usize,
    height: usize,
    /// Input columns (or crop columns) for each kept output column, and the horizontal pass.
    left: usize,
    top: usize,
    across: Option<Pass>,
    down: Option<Pass>,
    table: [[f32; 256]; 3],
}

impl ClipPreprocessor {
    /// The plan for `width × height` images.
    pub fn new(width: usize, height: usize) -> Self {
        let (rw, rh) = resized_size(width, height);
        let (left, top) = (crop_offset(rw), crop_offset(rh));
        let (cw, ch) = (INPUT_SIDE.min(rw), INPUT_SIDE.min(rh));
        let table = std::array::from_fn(|c| std::array::from_fn(|v| normalise(v as u8, c)));
        ClipPreprocessor {
            width,
            height,
            left,
            top,
            across: Pass::new(width, rw, left..left + cw),
            down: Pass::new(height, rh, top..top + ch),
            table,
        }
    }

    /// The image size this plan is for.
    pub fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    /// The 224×224 crop the encoder sees, as RGB bytes: (width, height, bytes).
    ///
    /// Both passes run as one kernel over whole rows: the horizontal one on the transposed
    /// image (input columns become rows), so every inner loop is a contiguous multiply-add.
    fn crop(&self, img: &Image) -> (usize, usize, Vec<u8>) {
        let (w, h) = (self.width, self.height);
        let across = match &self.across {
            Some(pass) => {
                let cw = pass.first.len();
                let columns = transpose(&img.rgb, h, w);
                let mut out = vec![0u8; cw * h * 3];
                resample_rows(&columns, h * 3, pass, &mut out);
                (cw, transpose(&out, cw, h))
            }
            None => {
                let cw = INPUT_SIDE.min(w);
                let mut out = Vec::with_capacity(h * cw * 3);
                for y in 0..h {
                    out.extend_from_slice(&img.rgb[(y * w + self.left) * 3..(y * w + self.left + cw) * 3]);
                }
                (cw, out)
            }
        };
        let (cw, rows) = across;
        let row_len = cw * 3;
        match &self.down {
            Some(pass) => {
                let ch = pass.first.len();
                let mut out = vec![0u8; ch * row_len];
                resample_rows(&rows, row_len, pass, &mut out);
                (cw, ch, out)
            }
            None => {
                let ch = INPUT_SIDE.min(h);
                (cw, ch, rows[self.top * row_len..(self.top + ch) * row_len].to_vec())
            }
        }
    }

    /// The CHW float32 tensor (`3 × 224 × 224`) of `img`, which must have this plan's size.
    pub fn run(&self, img: &Image) -> Vec<f32> {
        debug_assert_eq!((img.width, img.height), (self.width, self.height));
        let (cw, ch, crop) = self.crop(img);
        let partial = cw < INPUT_SIDE || ch < INPUT_SIDE;
        let plane = INPUT_SIDE * INPUT_SIDE;
        // Outside a smaller-than-224 crop the tensor holds black, normalised.
        let mut out = vec![0.0f32; 3 * plane];
        for (c, (plane, table)) in out.chunks_exact_mut(plane).zip(&self.table).enumerate() {
            if partial {
                plane.fill(table[0]);
            }
            for (dst, src) in plane.chunks_exact_mut(INPUT_SIDE).zip(crop.chunks_exact(cw * 3)) {
                for (d, px) in dst.iter_mut().zip(src.chunks_exact(3)) {
                    *d = table[usize::from(px[c])];
                }
            }
        }
        out
    }
}

/// Transposes `rows × cols` RGB pixels into `cols × rows`.
fn transpose(rgb: &[u8], rows: usize, cols: usize) -> Vec<u8> {
    let mut out = vec![0u8; rgb.len()];
    for (y, row) in rgb.chunks_exact(cols * 3).take(rows).enumerate() {
        for (x, px) in row.chunks_exact(3).enumerate() {
            let dst = (x * rows + y) * 3;
            out[dst] = px[0];
            out[dst + 1] = px[1];
            out[dst + 2] = px[2];
        }
    }
    out
}

/// Output row `i` of `out` = Pillow's fixed-point sum of `pass`'s weights times input rows
/// `first[i]..`, each `row_len` bytes. Integer arithmetic, so the vectorised build below gives
/// the same bytes as the plain one.
fn resample_rows(input: &[u8], row_len: usize, pass: &Pass, out: &mut [u8]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2, checked just above.
        unsafe { resample_rows_avx2(input, row_len, pass, out) };
        return;
    }
    resample_rows_body(input, row_len, pass, out);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn resample_rows_avx2(input: &[u8], row_len: usize, pass: &Pass, out: &mut [u8]) {
    resample_rows_body(input, row_len, pass, out);
}

#[inline(always)]
fn resample_rows_body(input: &[u8], row_len: usize, pass: &Pass, out: &mut [u8]) {
    let mut acc = vec![0i32; row_len];
    for (i, &first) in pass.first.iter().enumerate() {
        acc.fill(1 << (PRECISION_BITS - 1));
        for (k, &wk) in pass.weights(i).iter().enumerate() {
            if let Some(row) = input.get((first + k) * row_len..(first + k + 1) * row_len) {
                for (a, &p) in acc.iter_mut().zip(row) {
                    *a += i32::from(p) * wk;
                }
            }
        }
        for (o, &a) in out[i * row_len..(i + 1) * row_len].iter_mut().zip(&acc) {
            *o = clip8(a);
        }
    }
}

/// `(byte / 255 − mean) / std` in float32, as numpy computes it.
fn normalise(v: u8, c: usize) -> f32 {
    (f32::from(v) / 255.0 - CLIP_MEAN[c]) / CLIP_STD[c]
}

/// torchvision's `Resize(224)`: the short side to 224, the other scaled and truncated.
fn resized_size(w: usize, h: usize) -> (usize, usize) {
    if w < h {
        (INPUT_SIDE, (INPUT_SIDE as f64 * h as f64 / w as f64) as usize)
    } else {
        ((INPUT_SIDE as f64 * w as f64 / h as f64) as usize, INPUT_SIDE)
    }
}

/// `CenterCrop(224)`'s offset: `int(round((size - 224) / 2.0))`, Python's round-half-to-even.
fn crop_offset(size: usize) -> usize {
    ((size.saturating_sub(INPUT_SIDE)) as f64 / 2.0).round_ties_even() as usize
}

/// Pillow's `Image.resize((width, height), BICUBIC)` for an RGB image: a horizontal pass into
/// an 8-bit intermediate, then a vertical pass (each skipped when that side keeps its size).
/// The reference implementation the planned [`ClipPreprocessor`] is tested against.
pub fn resize_bicubic(img: &Image, width: usize, height: usize) -> Image {
    let mut cur = img.clone();
    if width != cur.width {
        let coeffs = coefficients(cur.width, width);
        let mut out = Image::filled(width, cur.height, [0, 0, 0]);
        for y in 0..cur.height {
            for (x, (xmin, w)) in coeffs.iter().enumerate() {
                for c in 0..3 {
                    let mut ss: i32 = 1 << (PRECISION_BITS - 1);
                    for (k, &wk) in w.iter().enumerate() {
                        ss += i32::from(cur.rgb[(y * cur.width + xmin + k) * 3 + c]) * wk;
                    }
                    out.rgb[(y * width + x) * 3 + c] = clip8(ss);
                }
            }
        }
        cur = out;
    }
    if height != cur.height {
        let coeffs = coefficients(cur.height, height);
        let mut out = Image::filled(cur.width, height, [0, 0, 0]);
        for (y, (ymin, w)) in coeffs.iter().enumerate() {
            for i in 0..cur.width * 3 {
                let mut ss: i32 = 1 << (PRECISION_BITS - 1);
                for (k, &wk) in w.iter().enumerate() {
                    ss += i32::from(cur.rgb[(ymin + k) * cur.width * 3 + i]) * wk;
                }
                out.rgb[y * cur.width * 3 + i] = clip8(ss);
            }
        }
        cur = out;
    }
    cur
}

/// torchvision `Resize(224)` then `CenterCrop(224)`: the 224×224 RGB image the encoder sees
/// (the straightforward way: the whole resize, then the crop).
pub fn resize_and_crop(img: &Image) -> Image {
    let (w, h) = (img.width, img.height);
    let (rw, rh) = resized_size(w, h);
    let resized = resize_bicubic(img, rw, rh);
    let (left, top) = (crop_offset(rw), crop_offset(rh));
    let mut out = Image::filled(INPUT_SIDE, INPUT_SIDE, [0, 0, 0]);
    for y in 0..INPUT_SIDE.min(rh) {
        for x in 0..INPUT_SIDE.min(rw) {
            let src = ((y + top) * rw + x + left) * 3;
            let dst = (y * INPUT_SIDE + x) * 3;
            out.rgb[dst..dst + 3].copy_from_slice(&resized.rgb[src..src + 3]);
        }
    }
    out
}

/// The full preprocessing: a CHW float32 tensor of `3 × 224 × 224` values,
/// `(pixel / 255 − mean) / std` per channel (plans it for the image's size; reuse a
/// [`ClipPreprocessor`] for many images).
pub fn clip_preprocess(img: &Image) -> Vec<f32> {
    ClipPreprocessor::new(img.width, img.height).run(img)
}
