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

fn clip8(v: i64) -> u8 {
    (v >> PRECISION_BITS).clamp(0, 255) as u8
}

/// Pillow's `Image.resize((width, height), BICUBIC)` for an RGB image: a horizontal pass into
/// an 8-bit intermediate, then a vertical pass (each skipped when that side keeps its size).
pub fn resize_bicubic(img: &Image, width: usize, height: usize) -> Image {
    let mut cur = img.clone();
    if width != cur.width {
        let coeffs = coefficients(cur.width, width);
        let mut out = Image::filled(width, cur.height, [0, 0, 0]);
        for y in 0..cur.height {
            for (x, (xmin, w)) in coeffs.iter().enumerate() {
                for c in 0..3 {
                    let mut ss: i64 = 1 << (PRECISION_BITS - 1);
                    for (k, &wk) in w.iter().enumerate() {
                        ss += i64::from(cur.rgb[(y * cur.width + xmin + k) * 3 + c]) * i64::from(wk);
                    }
                    out.rgb[(y * width + x) * 3 + c] = clip8(ss);
                }
            }
        }
        cur = out;
    }
    if height != cur.height {
        let coeffs = coefficients(cur.height, height);
        let row_len = cur.width * 3;
        let mut out = Image::filled(cur.width, height, [0, 0, 0]);
        let mut acc = vec![0i64; row_len];
        for (y, (ymin, w)) in coeffs.iter().enumerate() {
            // Accumulate whole input rows, so the inner loop runs along contiguous memory.
            acc.fill(1 << (PRECISION_BITS - 1));
            for (k, &wk) in w.iter().enumerate() {
                let row = &cur.rgb[(ymin + k) * row_len..(ymin + k + 1) * row_len];
                for (a, &p) in acc.iter_mut().zip(row) {
                    *a += i64::from(p) * i64::from(wk);
                }
            }
            for (o, &a) in out.rgb[y * row_len..(y + 1) * row_len].iter_mut().zip(&acc) {
                *o = clip8(a);
            }
        }
        cur = out;
    }
    cur
}

/// torchvision `Resize(224)` then `CenterCrop(224)`: the 224×224 RGB image the encoder sees.
pub fn resize_and_crop(img: &Image) -> Image {
    let (w, h) = (img.width, img.height);
    let (rw, rh) = if w < h {
        (INPUT_SIDE, (INPUT_SIDE as f64 * h as f64 / w as f64) as usize)
    } else {
        ((INPUT_SIDE as f64 * w as f64 / h as f64) as usize, INPUT_SIDE)
    };
    let resized = resize_bicubic(img, rw, rh);
    // int(round((size - 224) / 2.0)), Python's round-half-to-even.
    let offset = |size: usize| ((size.saturating_sub(INPUT_SIDE)) as f64 / 2.0).round_ties_even() as usize;
    let (left, top) = (offset(rw), offset(rh));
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
/// `(pixel / 255 − mean) / std` per channel.
pub fn clip_preprocess(img: &Image) -> Vec<f32> {
    let crop = resize_and_crop(img);
    let plane = INPUT_SIDE * INPUT_SIDE;
    let mut out = vec![0.0f32; 3 * plane];
    for (i, px) in crop.rgb.chunks_exact(3).enumerate() {
        for c in 0..3 {
            out[c * plane + i] = (f32::from(px[c]) / 255.0 - CLIP_MEAN[c]) / CLIP_STD[c];
        }
    }
    out
}
