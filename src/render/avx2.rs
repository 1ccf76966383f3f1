//! AVX2 versions of the renderer's hottest loops, chosen at run time on x86-64 CPUs that have
//! AVX2 (the four-lane code in `columns` and `texture` runs everywhere else), and the switches
//! and checks of the wider paths (AVX-512 for the house rasteriser). Each lane does the
//! same IEEE operations in the same order as the four-lane code (no fused multiply-add, no
//! approximations), so the pixels are the same with and without AVX2: the unit test below
//! renders frames both ways, and the render goldens hold on either path.

use std::arch::x86_64::*;

use std::sync::atomic::{AtomicBool, Ordering};

use wide::bytemuck::cast;
use wide::f32x4;

use super::columns::PlaneRows;
use super::texture::{BlendedRows, ColumnSampler, Texture};

/// Set by [`super::force_portable`]: take the four-lane paths even where AVX2 is available.
static PORTABLE: AtomicBool = AtomicBool::new(false);

/// See [`super::force_portable`].
pub(super) fn force_portable(on: bool) {
    PORTABLE.store(on, Ordering::Relaxed);
}

/// Whether this process takes the AVX2 paths: the CPU has AVX2 (std caches the check) and
/// [`super::force_portable`] is off.
#[inline]
pub(super) fn available() -> bool {
    !PORTABLE.load(Ordering::Relaxed) && std::arch::is_x86_feature_detected!("avx2")
}

/// Set by [`super::force_no_avx512`]: take the AVX2 paths even where AVX-512 is available.
static NO_AVX512: AtomicBool = AtomicBool::new(false);

/// See [`super::force_no_avx512`].
pub(super) fn force_no_avx512(on: bool) {
    NO_AVX512.store(on, Ordering::Relaxed);
}

/// Whether this process takes the AVX-512 paths: the CPU has AVX-512 F, DQ and VL, and neither
/// [`super::force_portable`] nor [`super::force_no_avx512`] is on.
#[inline]
pub(super) fn avx512_available() -> bool {
    available()
        && !NO_AVX512.load(Ordering::Relaxed)
        && std::arch::is_x86_feature_detected!("avx512f")
        && std::arch::is_x86_feature_detected!("avx512dq")
        && std::arch::is_x86_feature_detected!("avx512vl")
}

/// A wall strip's rows eight at a time, lit evenly by `light`: the arithmetic of
/// `Strip::rows` (heights in f64 from `ndc`, the texture row and weight, the blended texel
/// rows' pair, the light) for rows `0..n` of `out`, where `n` is the largest multiple of eight
/// rows `out` holds; returns `n` (the rest is left to the four-lane code). `ndc` holds the
/// normalised device y of `out`'s rows.
#[target_feature(enable = "avx2")]
#[allow(clippy::too_many_arguments)]
pub(super) fn wall_rows(
    ndc: &[f64],
    eye_height: f64,
    scale: f64,
    inv_metres: f32,
    column: &ColumnSampler,
    rows: &BlendedRows,
    light: f32,
    out: &mut [f32x4],
) -> usize {
    let done = out.len() / 8 * 8;
    let (eye, scale) = (_mm256_set1_pd(eye_height), _mm256_set1_pd(scale));
    let (inv, n, half, light) =
        (_mm256_set1_ps(inv_metres), _mm256_set1_ps(column.texels()), _mm256_set1_ps(0.5), _mm256_set1_ps(light));
    for (chunk, ndc) in out[..done].chunks_exact_mut(8).zip(ndc.chunks_exact(8)) {
        let height = |four: &[f64]| -> __m128 {
            let four: [f64; 4] = four.try_into().unwrap_or_default();
            _mm256_cvtpd_ps(_mm256_add_pd(eye, _mm256_mul_pd(cast::<[f64; 4], __m256d>(four), scale)))
        };
        let h = _mm256_set_m128(height(&ndc[4..]), height(&ndc[..4]));
        let y = _mm256_sub_ps(_mm256_mul_ps(_mm256_mul_ps(h, inv), n), half);
        let y0 = floor8(y);
        let fy = _mm256_sub_ps(y, _mm256_cvtepi32_ps(y0));
        let first: [i32; 8] = cast(y0);
        for (k, two) in chunk.chunks_exact_mut(2).enumerate() {
            let ([ta, sa], [tb, sb]) = (column.pair(first[2 * k], rows), column.pair(first[2 * k + 1], rows));
            let wide = |a: f32x4, b: f32x4| _mm256_set_m128(cast(b), cast(a));
            let (top, step) = (wide(ta, tb), wide(sa, sb));
            let px: [f32x4; 2] = cast(_mm256_mul_ps(_mm256_add_ps(top, _mm256_mul_ps(step, pair_lanes(fy, k))), light));
            two.copy_from_slice(&px);
        }
    }
    done
}

/// Lane `2 · pair` of `v` in the low four lanes and lane `2 · pair + 1` in the high four: two
/// pixels' weights, for blending two pixels' texels in one instruction.
#[inline]
#[target_feature(enable = "avx2")]
pub(super) fn pair_lanes(v: __m256, pair: usize) -> __m256 {
    let lanes = _mm256_setr_epi32(0, 0, 0, 0, 1, 1, 1, 1);
    _mm256_permutevar8x32_ps(v, _mm256_add_epi32(lanes, _mm256_set1_epi32(2 * pair as i32)))
}

/// Floor or ceiling rows eight at a time: the arithmetic of `Shader::horizontal_rows` (the plane
/// point under each row, its footprint and mip level, eight texture samples, the light of the
/// two halves from `light`, sky where a row sees no plane) for rows `first..first + n` into
/// `out[..n]`, where `n` is the largest multiple of eight rows `out` holds; returns `n`.
#[target_feature(enable = "avx2")]
#[allow(clippy::too_many_arguments)]
pub(super) fn plane_rows(
    plane: &PlaneRows,
    first: usize,
    (k, k2): (f32, f32),
    texture: &Texture,
    (texels_per_metre2, inv_metres): (f32, f32),
    light: impl Fn(f32x4, f32x4, u32) -> (f32x4, u32),
    sky: f32x4,
    out: &mut [f32x4],
) -> usize {
    let done = out.len() / 8 * 8;
    let (k, k2, tpm2, inv) =
        (_mm256_set1_ps(k), _mm256_set1_ps(k2), _mm256_set1_ps(texels_per_metre2), _mm256_set1_ps(inv_metres));
    for (chunk, y) in out[..done].chunks_exact_mut(8).zip((first..).step_by(8)) {
        let eight =
            |column: &[f32]| -> __m256 { cast::<[f32; 8], __m256>(column[y..y + 8].try_into().unwrap_or_default()) };
        let wx = _mm256_add_ps(eight(&plane.base_x), _mm256_mul_ps(k, eight(&plane.step_x)));
        let wz = _mm256_add_ps(eight(&plane.base_z), _mm256_mul_ps(k, eight(&plane.step_z)));
        // `f32x4::max`: the first operand where the second is NaN.
        let (across2, down2) = (eight(&plane.across2), _mm256_mul_ps(eight(&plane.down2), k2));
        let footprint2 =
            _mm256_blendv_ps(_mm256_max_ps(across2, down2), across2, _mm256_cmp_ps::<_CMP_UNORD_Q>(down2, down2));
        let lod = _mm256_mul_ps(
            _mm256_set1_ps(0.5),
            log2_approx8(_mm256_max_ps(_mm256_mul_ps(footprint2, tpm2), _mm256_set1_ps(1e-12))),
        );
        let samples = texture.sample8(_mm256_mul_ps(wx, inv), _mm256_mul_ps(wz, inv), lod);
        let (wx, wz): ([f32x4; 2], [f32x4; 2]) = (cast(wx), cast(wz));
        for (half, (pixels, samples)) in chunk.chunks_exact_mut(4).zip(samples.chunks_exact(4)).enumerate() {
            let (lights, lit) = light(wx[half], wz[half], plane.seen4(y + 4 * half));
            let lights = lights.to_array();
            for (l, px) in pixels.iter_mut().enumerate() {
                *px = if lit & (1 << l) != 0 { samples[l] * f32x4::splat(lights[l]) } else { sky };
            }
        }
    }
    done
}

/// `columns::log2_approx4` in eight lanes (the same bit arithmetic).
#[inline]
#[target_feature(enable = "avx2")]
fn log2_approx8(x: __m256) -> __m256 {
    let bits = _mm256_castps_si256(x);
    let exponent = _mm256_sub_epi32(
        _mm256_and_si256(_mm256_srli_epi32::<23>(bits), _mm256_set1_epi32(0xff)),
        _mm256_set1_epi32(127),
    );
    let mantissa =
        _mm256_or_si256(_mm256_and_si256(bits, _mm256_set1_epi32(0x007f_ffff)), _mm256_set1_epi32(0x3f80_0000));
    _mm256_add_ps(_mm256_cvtepi32_ps(exponent), _mm256_sub_ps(_mm256_castsi256_ps(mantissa), _mm256_set1_ps(1.0)))
}

/// Rows of four pixel columns (colours in 0..=255, one slice per column) as RGB bytes: row
/// `y`'s four pixels go to `rgb[y · stride + offset..][..12]`. Rounds and saturates as
/// `columns::to_bytes` does: `(v + 0.5) as u8` in each channel.
#[target_feature(enable = "avx2")]
pub(super) fn write_block(columns: [&[f32x4]; 4], rgb: &mut [u8], stride: usize, offset: usize) {
    let (half, max) = (_mm256_set1_ps(0.5), _mm256_set1_ps(255.0));
    let int = |[a, b]: [f32x4; 2]| {
        // Built from the two registers, not through memory (two 16-byte stores read back as
        // one 32-byte load stall store-to-load forwarding).
        let v = _mm256_add_ps(_mm256_set_m128(cast(b), cast(a)), half);
        // Lanes not above 0 (NaN among them) become 0; then no NaN is left for the minimum.
        let v = _mm256_and_ps(v, _mm256_cmp_ps::<_CMP_GT_OQ>(v, _mm256_setzero_ps()));
        _mm256_cvttps_epi32(_mm256_min_ps(v, max))
    };
    // Each pixel's R, G, B bytes, dropping the fourth.
    let rgb_only = _mm_setr_epi8(0, 1, 2, 4, 5, 6, 8, 9, 10, 12, 13, 14, -1, -1, -1, -1);
    let [c0, c1, c2, c3] = columns;
    let pixels = c0.iter().zip(c1).zip(c2.iter().zip(c3));
    for (row, ((&p0, &p1), (&p2, &p3))) in rgb.chunks_exact_mut(stride).zip(pixels) {
        // Saturated to 16 bits in 128-bit halves: pixels 0, 2 | 1, 3; then in order.
        let words = _mm256_permute4x64_epi64::<0b11_01_10_00>(_mm256_packs_epi32(int([p0, p1]), int([p2, p3])));
        let bytes = _mm_packus_epi16(_mm256_castsi256_si128(words), _mm256_extracti128_si256::<1>(words));
        let packed: [u8; 16] = cast(_mm_shuffle_epi8(bytes, rgb_only));
        if let Some(out) = row.get_mut(offset..offset + 12) {
            out.copy_from_slice(&packed[..12]);
        }
    }
}

/// `floor` of eight lanes as integers, as the four-lane `floor4` computes it: truncation that
/// saturates and takes NaN to 0 (as `as i32` does), one less where truncation went up.
#[inline]
#[target_feature(enable = "avx2")]
pub(super) fn floor8(x: __m256) -> __m256i {
    let non_nan = _mm256_and_ps(x, _mm256_cmp_ps::<_CMP_EQ_OQ>(x, x));
    let to_max = _mm256_castps_si256(_mm256_cmp_ps::<_CMP_GE_OQ>(x, _mm256_set1_ps(2147483648.0)));
    let i = _mm256_xor_si256(to_max, _mm256_cvttps_epi32(non_nan));
    // The comparison's all-ones lanes are −1.
    let went_up = _mm256_castps_si256(_mm256_cmp_ps::<_CMP_GT_OQ>(_mm256_cvtepi32_ps(i), x));
    _mm256_add_epi32(i, went_up)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Whether the CPU has AVX2, whatever [`force_portable`] says (another test may have set it).
    fn cpu_has_avx2() -> bool {
        std::arch::is_x86_feature_detected!("avx2")
    }

    #[test]
    fn frames_are_the_same_with_and_without_avx2() {
        use crate::agent::{Agent, RandomAgent};
        use crate::env::{MazeConfig, MazeEnv};
        use crate::render::{RenderSettings, Renderer, default_textures};
        use crate::seed::SeedTree;
        use crate::world::TestSetName;
        if !cpu_has_avx2() {
            eprintln!("no AVX2 on this CPU: only the four-lane paths exist here");
            return;
        }
        let mut frames = 0;
        for (name, maze) in [("paper-s3", 0), ("paper-s3", 7), ("paper-s5", 3)] {
            let testset = TestSetName::parse(name).unwrap();
            let mut env = MazeEnv::new(MazeConfig::paper(testset.size), testset.stream(maze)).unwrap();
            let mut agent = RandomAgent::new(&SeedTree::new(5).child(name), 3);
            let mut last = env.reset();
            let mut poses = vec![last.pose];
            while poses.len() < 60 && !last.done {
                let choice = agent.act(&crate::agent::View { step: last.step, observation: None, goal: None }).unwrap();
                if let Some(outcome) = env.step(crate::env::Action::ALL[choice.action]) {
                    last = outcome;
                    poses.push(last.pose);
                }
            }
            let scene = env.scene().unwrap();
            for (w, h) in [(224, 224), (80, 60), (37, 23), (161, 97)] {
                let renderer = Renderer::new(scene, default_textures(), RenderSettings::sized(w, h));
                for pose in &poses {
                    force_portable(false);
                    let fast = renderer.render(pose);
                    force_portable(true);
                    let portable = renderer.render(pose);
                    force_portable(false);
                    assert_eq!(fast, portable, "{name} maze {maze} {w}x{h} {pose:?}");
                    frames += 1;
                }
            }
        }
        assert!(frames > 400, "{frames} frames compared");
    }

    #[test]
    fn log2_approx8_is_log2_approx_in_every_lane() {
        if !cpu_has_avx2() {
            return;
        }
        let values = [1e-12, 0.3, 1.0, 1.5, 2.0, 1000.0, 3.4e38, 1e-40];
        // SAFETY: the CPU has AVX2 (checked above).
        let got: [f32; 8] = cast(unsafe { log2_approx8(cast(values)) });
        assert_eq!(got.map(f32::to_bits), values.map(|v| crate::render::columns::log2_approx(v).to_bits()));
    }

    #[test]
    fn floor8_is_floor4_in_every_lane() {
        if !cpu_has_avx2() {
            return;
        }
        let awkward = [
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            -1.5,
            -1.0,
            -0.5,
            -0.0,
            0.0,
            0.5,
            1.0,
            2147483648.0,
            -2147483904.0,
            1e-45,
            -1e-45,
            8388607.5,
            -8388607.5,
        ];
        for chunk in awkward.chunks(8) {
            let lanes: [f32; 8] = chunk.try_into().unwrap();
            // SAFETY: the CPU has AVX2 (checked above).
            let got: [i32; 8] = cast(unsafe { floor8(cast(lanes)) });
            // `floor4`'s definition (wrapping where a value below −2^31 saturated).
            let want = lanes.map(|v| if (v as i32 as f32) > v { (v as i32).wrapping_sub(1) } else { v as i32 });
            assert_eq!(got, want, "{lanes:?}");
        }
    }
}
