//! The towers' arithmetic for a block of input rows: forward and hand-derived backward of
//! LSTM(h) → Dense h tanh → Dense h tanh → a linear output, as a few matrix products per time
//! step (`matrixmultiply`'s sgemm) with the gate math fused into one vectorised pass, in
//! workspaces allocated once. Every product and sum has a fixed order that depends only on the
//! block's size, never on the thread count.

/// Offsets of one tower's parameters in its flat vector, in name order (the checkpoint's:
/// `d1.bias`, `d1.weight`, `d2.bias`, `d2.weight`, `lstm.bias_hh_l0`, `lstm.bias_ih_l0`,
/// `lstm.weight_hh_l0`, `lstm.weight_ih_l0`, `out.bias`, `out.weight`; torch layouts).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Layout {
    /// Features per observation.
    pub input: usize,
    /// Observations per sequence.
    pub n_stack: usize,
    /// LSTM and dense width.
    pub hidden: usize,
    /// Outputs of the last layer.
    pub outputs: usize,
}

/// A parameter of a tower: its name below the tower's prefix and its dimensions.
pub struct Param {
    /// `d1.bias`, ..., in name order.
    pub name: &'static str,
    /// Torch layout: `[out, in]` for weights.
    pub dims: Vec<usize>,
    /// Where it starts in the flat vector.
    pub offset: usize,
}

impl Layout {
    /// The parameters in name order with their offsets.
    pub fn params(&self) -> Vec<Param> {
        let (i, h, o) = (self.input, self.hidden, self.outputs);
        let list: [(&'static str, Vec<usize>); 10] = [
            ("d1.bias", vec![h]),
            ("d1.weight", vec![h, h]),
            ("d2.bias", vec![h]),
            ("d2.weight", vec![h, h]),
            ("lstm.bias_hh_l0", vec![4 * h]),
            ("lstm.bias_ih_l0", vec![4 * h]),
            ("lstm.weight_hh_l0", vec![4 * h, h]),
            ("lstm.weight_ih_l0", vec![4 * h, i]),
            ("out.bias", vec![o]),
            ("out.weight", vec![o, h]),
        ];
        let mut offset = 0;
        list.into_iter()
            .map(|(name, dims)| {
                let p = Param { name, offset, dims };
                offset += p.dims.iter().product::<usize>();
                p
            })
            .collect()
    }

    /// Floats in the flat vector.
    pub fn len(&self) -> usize {
        let (i, h, o) = (self.input, self.hidden, self.outputs);
        2 * (h + h * h) + 8 * h + 4 * h * h + 4 * h * i + o + o * h
    }

    fn at(&self) -> Offsets {
        let (i, h, o) = (self.input, self.hidden, self.outputs);
        let d1_b = 0;
        let d1_w = d1_b + h;
        let d2_b = d1_w + h * h;
        let d2_w = d2_b + h;
        let b_hh = d2_w + h * h;
        let b_ih = b_hh + 4 * h;
        let w_hh = b_ih + 4 * h;
        let w_ih = w_hh + 4 * h * h;
        let out_b = w_ih + 4 * h * i;
        let out_w = out_b + o;
        Offsets { d1_b, d1_w, d2_b, d2_w, b_hh, b_ih, w_hh, w_ih, out_b, out_w }
    }

    /// Multiply-adds ×2 of the forward pass of one row, and of its backward pass (the
    /// gradients of every parameter and of the hidden states; none of the input).
    pub fn flops(&self) -> [f64; 2] {
        let (i, h, o, n) = (self.input as f64, self.hidden as f64, self.outputs as f64, self.n_stack as f64);
        let lstm_x = 2.0 * n * i * 4.0 * h;
        let lstm_h = 2.0 * (n - 1.0) * h * 4.0 * h;
        let dense = 2.0 * (2.0 * h * h + h * o);
        // Backward: dW_ih, dW_hh and dh through W_hh (n − 1 steps), each dense layer's dW and dx.
        [lstm_x + lstm_h + dense, lstm_x + 2.0 * lstm_h + 2.0 * dense]
    }
}

#[derive(Clone, Copy)]
struct Offsets {
    d1_b: usize,
    d1_w: usize,
    d2_b: usize,
    d2_w: usize,
    b_hh: usize,
    b_ih: usize,
    w_hh: usize,
    w_ih: usize,
    out_b: usize,
    out_w: usize,
}

/// The activations of one block's forward pass and the buffers of its backward pass, for up
/// to `capacity` rows; reused from block to block.
pub struct Work {
    layout: Layout,
    capacity: usize,
    rows: usize,
    /// Inputs, time-major: `[n_stack, rows, input]`.
    x: Vec<f32>,
    /// Activated gates i, f, g, o per step: `[n_stack, rows, 4h]`.
    gates: Vec<f32>,
    /// Cell states `[n_stack, rows, h]`, their tanh, and the hidden states.
    c: Vec<f32>,
    tc: Vec<f32>,
    h: Vec<f32>,
    /// The dense layers' outputs `[rows, h]` and the last layer's `[rows, outputs]`.
    y1: Vec<f32>,
    y2: Vec<f32>,
    out: Vec<f32>,
    /// Gradients of the gates' pre-activations `[n_stack, rows, 4h]`.
    dz: Vec<f32>,
    /// Gradients of the hidden and cell state `[rows, h]`, and of a dense layer's output.
    dh: Vec<f32>,
    dc: Vec<f32>,
    dy: Vec<f32>,
    /// The cell state before the first step, `[rows, h]` zeros.
    zeros: Vec<f32>,
}

impl Work {
    /// Buffers for blocks of up to `capacity` rows of a tower of `layout`.
    pub fn new(layout: Layout, capacity: usize) -> Self {
        let (n, h, i, o) = (layout.n_stack, layout.hidden, layout.input, layout.outputs);
        let r = capacity;
        Work {
            layout,
            capacity,
            rows: 0,
            x: vec![0.0; n * r * i],
            gates: vec![0.0; n * r * 4 * h],
            c: vec![0.0; n * r * h],
            tc: vec![0.0; n * r * h],
            h: vec![0.0; n * r * h],
            y1: vec![0.0; r * h],
            y2: vec![0.0; r * h],
            out: vec![0.0; r * o],
            dz: vec![0.0; n * r * 4 * h],
            dh: vec![0.0; r * h],
            dc: vec![0.0; r * h],
            dy: vec![0.0; r * h],
            zeros: vec![0.0; r * h],
        }
    }

    /// Loads `rows` input sequences: `row(k)` is sequence k, `n_stack × input` floats, oldest
    /// observation first.
    pub fn load<'a>(&mut self, rows: usize, row: impl Fn(usize) -> &'a [f32]) {
        assert!(rows <= self.capacity, "a block of {rows} rows in a workspace of {}", self.capacity);
        let (n, i) = (self.layout.n_stack, self.layout.input);
        self.rows = rows;
        for k in 0..rows {
            let seq = row(k);
            assert_eq!(seq.len(), n * i, "an input sequence of {} floats, the network takes {}", seq.len(), n * i);
            for t in 0..n {
                self.x[(t * rows + k) * i..][..i].copy_from_slice(&seq[t * i..][..i]);
            }
        }
    }

    /// The last layer's outputs of the loaded rows, `[rows, outputs]`, after [`forward`].
    pub fn outputs(&self) -> &[f32] {
        &self.out[..self.rows * self.layout.outputs]
    }
}

/// The forward pass of the tower `p` (its flat parameters) over the rows loaded in `w`.
pub fn forward(p: &[f32], w: &mut Work) {
    let l = w.layout;
    assert_eq!(p.len(), l.len(), "parameters of another shape");
    let (n, h, i, o, r) = (l.n_stack, l.hidden, l.input, l.outputs, w.rows);
    if r == 0 {
        return;
    }
    let at = l.at();
    let g4 = 4 * h;
    // Gates' pre-activations: both biases, then x·W_ihᵀ for every step in one product.
    let gates = &mut w.gates[..n * r * g4];
    for row in gates.chunks_exact_mut(g4) {
        for ((z, a), b) in row.iter_mut().zip(&p[at.b_ih..][..g4]).zip(&p[at.b_hh..][..g4]) {
            *z = a + b;
        }
    }
    gemm(n * r, i, g4, &w.x[..n * r * i], (i, 1), &p[at.w_ih..][..g4 * i], (1, i), 1.0, gates, g4);
    for t in 0..n {
        let z = &mut w.gates[t * r * g4..][..r * g4];
        if t > 0 {
            gemm(r, h, g4, &w.h[(t - 1) * r * h..][..r * h], (h, 1), &p[at.w_hh..][..g4 * h], (1, h), 1.0, z, g4);
        }
        let (c_before, c_now) = w.c.split_at_mut(t * r * h);
        let c_prev = if t > 0 { &c_before[(t - 1) * r * h..] } else { &w.zeros[..r * h] };
        simd::lstm_forward(
            z,
            c_prev,
            &mut c_now[..r * h],
            &mut w.tc[t * r * h..][..r * h],
            &mut w.h[t * r * h..][..r * h],
            h,
        );
    }
    let last = &w.h[(n - 1) * r * h..][..r * h];
    dense(r, h, h, last, &p[at.d1_w..][..h * h], &p[at.d1_b..][..h], &mut w.y1[..r * h]);
    simd::tanh_in_place(&mut w.y1[..r * h]);
    dense(r, h, h, &w.y1[..r * h], &p[at.d2_w..][..h * h], &p[at.d2_b..][..h], &mut w.y2[..r * h]);
    simd::tanh_in_place(&mut w.y2[..r * h]);
    dense(r, h, o, &w.y2[..r * h], &p[at.out_w..][..o * h], &p[at.out_b..][..o], &mut w.out[..r * o]);
}

/// The backward pass after [`forward`]: from the gradients of the loss with respect to the
/// loaded rows' outputs, `g_out` (`[rows, outputs]`), writes the gradient of every parameter
/// into `grad` (overwriting it; laid out as the parameters).
pub fn backward(p: &[f32], w: &mut Work, g_out: &[f32], grad: &mut [f32]) {
    let l = w.layout;
    assert_eq!((p.len(), grad.len()), (l.len(), l.len()), "parameters of another shape");
    let (n, h, i, o, r) = (l.n_stack, l.hidden, l.input, l.outputs, w.rows);
    assert_eq!(g_out.len(), r * o, "output gradients of another shape");
    let at = l.at();
    let g4 = 4 * h;
    if r == 0 {
        grad.fill(0.0);
        return;
    }
    // The output layer: dW = g_outᵀ·y2, db = Σ g_out, dy2 = g_out·W.
    let (y1, y2) = (&w.y1[..r * h], &w.y2[..r * h]);
    gemm(o, r, h, g_out, (1, o), y2, (h, 1), 0.0, &mut grad[at.out_w..][..o * h], h);
    column_sums(g_out, o, &mut grad[at.out_b..][..o]);
    let dy = &mut w.dy[..r * h];
    gemm(r, o, h, g_out, (o, 1), &p[at.out_w..][..o * h], (h, 1), 0.0, dy, h);
    // Dense 2 and dense 1 (tanh): da = dy ⊙ (1 − y²).
    simd::tanh_backward(dy, y2);
    gemm(h, r, h, dy, (1, h), y1, (h, 1), 0.0, &mut grad[at.d2_w..][..h * h], h);
    column_sums(dy, h, &mut grad[at.d2_b..][..h]);
    let dy1 = &mut w.dh[..r * h];
    gemm(r, h, h, dy, (h, 1), &p[at.d2_w..][..h * h], (h, 1), 0.0, dy1, h);
    simd::tanh_backward(dy1, y1);
    let last = &w.h[(n - 1) * r * h..][..r * h];
    gemm(h, r, h, dy1, (1, h), last, (h, 1), 0.0, &mut grad[at.d1_w..][..h * h], h);
    column_sums(dy1, h, &mut grad[at.d1_b..][..h]);
    // dh of the last step: dy1·W1.
    let dh = &mut w.dy[..r * h];
    gemm(r, h, h, &w.dh[..r * h], (h, 1), &p[at.d1_w..][..h * h], (h, 1), 0.0, dh, h);
    w.dc[..r * h].fill(0.0);
    for t in (0..n).rev() {
        let c_prev = if t > 0 { &w.c[(t - 1) * r * h..][..r * h] } else { &w.zeros[..r * h] };
        simd::lstm_backward(
            &w.gates[t * r * g4..][..r * g4],
            c_prev,
            &w.tc[t * r * h..][..r * h],
            &w.dy[..r * h],
            &mut w.dc[..r * h],
            &mut w.dz[t * r * g4..][..r * g4],
            h,
        );
        if t > 0 {
            // dh of the step before: dz·W_hh.
            gemm(
                r,
                g4,
                h,
                &w.dz[t * r * g4..][..r * g4],
                (g4, 1),
                &p[at.w_hh..][..g4 * h],
                (h, 1),
                0.0,
                &mut w.dy[..r * h],
                h,
            );
        }
    }
    // The LSTM's weights over every step at once: dW_ih = dzᵀ·x, dW_hh = dz[1..]ᵀ·h[..n−1].
    let dz = &w.dz[..n * r * g4];
    gemm(g4, n * r, i, dz, (1, g4), &w.x[..n * r * i], (i, 1), 0.0, &mut grad[at.w_ih..][..g4 * i], i);
    if n > 1 {
        let k = (n - 1) * r;
        gemm(g4, k, h, &dz[r * g4..], (1, g4), &w.h[..k * h], (h, 1), 0.0, &mut grad[at.w_hh..][..g4 * h], h);
    } else {
        grad[at.w_hh..][..g4 * h].fill(0.0);
    }
    column_sums(dz, g4, &mut grad[at.b_ih..][..g4]);
    let (b_hh, b_ih) = grad[at.b_hh..].split_at_mut(g4);
    b_hh.copy_from_slice(&b_ih[..g4]);
}

/// `y = x·Wᵀ + b` for `rows` rows: x `[rows, k]`, W `[n, k]` (torch layout), b `[n]`.
fn dense(rows: usize, k: usize, n: usize, x: &[f32], weight: &[f32], bias: &[f32], y: &mut [f32]) {
    for row in y.chunks_exact_mut(n) {
        row.copy_from_slice(bias);
    }
    gemm(rows, k, n, x, (k, 1), weight, (1, k), 1.0, y, n);
}

/// `sums[j] = Σ_rows m[row, j]`, rows in order.
fn column_sums(m: &[f32], cols: usize, sums: &mut [f32]) {
    sums.fill(0.0);
    for row in m.chunks_exact(cols) {
        for (s, v) in sums.iter_mut().zip(row) {
            *s += v;
        }
    }
}

/// `C = beta·C + A·B` for an `m × k` matrix A and a `k × n` matrix B given by (row, column)
/// strides, into the row-major `m × n` matrix C with row stride `rsc`.
#[allow(clippy::too_many_arguments)]
fn gemm(
    m: usize,
    k: usize,
    n: usize,
    a: &[f32],
    (rsa, csa): (usize, usize),
    b: &[f32],
    (rsb, csb): (usize, usize),
    beta: f32,
    c: &mut [f32],
    rsc: usize,
) {
    if m == 0 || n == 0 {
        return;
    }
    let last = |rows: usize, cols: usize, rs: usize, cs: usize| (rows - 1) * rs + (cols - 1) * cs;
    assert!(k == 0 || last(m, k, rsa, csa) < a.len(), "gemm: A out of bounds");
    assert!(k == 0 || last(k, n, rsb, csb) < b.len(), "gemm: B out of bounds");
    assert!(last(m, n, rsc, 1) < c.len(), "gemm: C out of bounds");
    // SAFETY: every element the product reads or writes lies inside the slices (checked above).
    unsafe {
        matrixmultiply::sgemm(
            m,
            k,
            n,
            1.0,
            a.as_ptr(),
            rsa as isize,
            csa as isize,
            b.as_ptr(),
            rsb as isize,
            csb as isize,
            beta,
            c.as_mut_ptr(),
            rsc as isize,
            1,
        );
    }
}

/// Element-wise passes, compiled twice: for AVX2 with FMA (picked at run time) and for the
/// baseline. Both give the same bits (the same IEEE operations in the same order; no fused
/// multiply-add).
pub mod simd {
    /// e^x for x in [−87, 88] (Cephes' `expf`: ≤ 2 ulp), by the exponent and a polynomial.
    #[inline(always)]
    pub fn exp(x: f32) -> f32 {
        let x = x.clamp(-87.0, 88.0);
        // n = round(x / ln 2) by the 1.5·2²³ trick (pure adds; exact for |n| < 2²²).
        let shift = 12_582_912.0f32;
        let t = x * std::f32::consts::LOG2_E + shift;
        let n = t - shift;
        let r = (x - n * 0.693_359_4) - n * -2.121_944_4e-4;
        let z = r * r;
        let y = ((((((1.987_569_1e-4 * r + 1.398_199_9e-3) * r + 8.333_452e-3) * r + 4.166_579_6e-2) * r
            + 1.666_666_5e-1)
            * r
            + 0.5)
            * z
            + r)
            + 1.0;
        // 2ⁿ from t's low mantissa bits, which hold n (integer operations only, so the pass
        // stays vectorised).
        y * f32::from_bits(t.to_bits().wrapping_sub(shift.to_bits()).wrapping_add(127) << 23)
    }

    /// The logistic function 1 / (1 + e^−x) (within 3 ulp).
    #[inline(always)]
    pub fn sigmoid(x: f32) -> f32 {
        1.0 / (1.0 + exp(-x))
    }

    /// tanh(x): a rational minimax approximation on [−7.9, 7.9] (Eigen's), x itself for
    /// |x| < 0.0004 (within 7 ulp).
    #[inline(always)]
    pub fn tanh(x: f32) -> f32 {
        let c = x.clamp(-7.905_311, 7.905_311);
        let x2 = c * c;
        let p = ((((((-2.760_768_5e-16 * x2 + 2.000_188e-13) * x2 - 8.604_672e-11) * x2 + 5.122_297e-8) * x2
            + 1.485_722_4e-5)
            * x2
            + 6.372_619_3e-4)
            * x2
            + 4.893_524_6e-3)
            * c;
        let q = ((1.198_258_4e-6 * x2 + 1.185_347_1e-4) * x2 + 2.268_434_6e-3) * x2 + 4.893_525e-3;
        if x.abs() < 0.0004 { x } else { p / q }
    }

    macro_rules! dispatch {
        ($(#[$doc:meta])* pub fn $name:ident / $inner:ident / $avx:ident ($($arg:ident : $ty:ty),*) $body:block) => {
            #[inline(always)]
            pub(super) fn $inner($($arg: $ty),*) $body

            #[cfg(target_arch = "x86_64")]
            #[target_feature(enable = "avx2,fma")]
            pub(super) fn $avx($($arg: $ty),*) {
                $inner($($arg),*)
            }

            $(#[$doc])*
            pub fn $name($($arg: $ty),*) {
                #[cfg(target_arch = "x86_64")]
                if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
                    // SAFETY: the CPU has the features the function is compiled for.
                    return unsafe { $avx($($arg),*) };
                }
                $inner($($arg),*)
            }
        };
    }

    dispatch! {
        /// One LSTM step's gate math over `z` (`[rows, 4h]` pre-activations, replaced by the
        /// activated gates i, f, g, o): c = f·c_prev + i·g, tc = tanh c, h = o·tc.
        pub fn lstm_forward / lstm_forward_impl / lstm_forward_avx2 (
            z: &mut [f32], c_prev: &[f32], c: &mut [f32], tc: &mut [f32], h_out: &mut [f32], h: usize
        ) {
            for (k, zr) in z.chunks_exact_mut(4 * h).enumerate() {
                let (zi, rest) = zr.split_at_mut(h);
                let (zf, rest) = rest.split_at_mut(h);
                let (zg, zo) = rest.split_at_mut(h);
                let (cr, tr, hr) = (&mut c[k * h..][..h], &mut tc[k * h..][..h], &mut h_out[k * h..][..h]);
                let cp = &c_prev[k * h..][..h];
                for j in 0..h {
                    let (i, f, g, o) = (sigmoid(zi[j]), sigmoid(zf[j]), tanh(zg[j]), sigmoid(zo[j]));
                    let cj = f * cp[j] + i * g;
                    let t = tanh(cj);
                    (zi[j], zf[j], zg[j], zo[j]) = (i, f, g, o);
                    (cr[j], tr[j], hr[j]) = (cj, t, o * t);
                }
            }
        }
    }

    dispatch! {
        /// One LSTM step backwards: from dh (of this step's h) and dc (carried from the step
        /// after, replaced by the step before's), the gates' pre-activation gradients `dz`.
        pub fn lstm_backward / lstm_backward_impl / lstm_backward_avx2 (
            gates: &[f32], c_prev: &[f32], tc: &[f32], dh: &[f32], dc: &mut [f32], dz: &mut [f32], h: usize
        ) {
            for (k, (gr, dzr)) in gates.chunks_exact(4 * h).zip(dz.chunks_exact_mut(4 * h)).enumerate() {
                let (gi, gf, gg, go) = (&gr[..h], &gr[h..2 * h], &gr[2 * h..3 * h], &gr[3 * h..]);
                let (dzi, rest) = dzr.split_at_mut(h);
                let (dzf, rest) = rest.split_at_mut(h);
                let (dzg, dzo) = rest.split_at_mut(h);
                let (tr, dhr, dcr) = (&tc[k * h..][..h], &dh[k * h..][..h], &mut dc[k * h..][..h]);
                let cp = &c_prev[k * h..][..h];
                for j in 0..h {
                    let (i, f, g, o, t) = (gi[j], gf[j], gg[j], go[j], tr[j]);
                    let d = dcr[j] + dhr[j] * o * (1.0 - t * t);
                    dzi[j] = d * g * (i * (1.0 - i));
                    dzf[j] = d * cp[j] * (f * (1.0 - f));
                    dzg[j] = d * i * (1.0 - g * g);
                    dzo[j] = dhr[j] * t * (o * (1.0 - o));
                    dcr[j] = d * f;
                }
            }
        }
    }

    dispatch! {
        /// `y = tanh(y)` element-wise.
        pub fn tanh_in_place / tanh_in_place_impl / tanh_in_place_avx2 (y: &mut [f32]) {
            for v in y.iter_mut() {
                *v = tanh(*v);
            }
        }
    }

    dispatch! {
        /// `d = d ⊙ (1 − y²)`: through a tanh layer whose output was `y`.
        pub fn tanh_backward / tanh_backward_impl / tanh_backward_avx2 (d: &mut [f32], y: &[f32]) {
            for (g, v) in d.iter_mut().zip(y) {
                *g *= 1.0 - v * v;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::simd;

    #[test]
    fn the_activations_are_accurate_and_the_same_bits_on_both_paths() {
        let xs: Vec<f32> =
            (-400_000..=400_000).map(|i| i as f32 * 5e-5).chain([-100.0, -88.5, 90.0, 1e-6, -3e-5]).collect();
        let (mut relative, mut absolute) = (0.0f64, 0.0f64);
        for &x in &xs {
            let xd = f64::from(x);
            for (got, want) in [(simd::sigmoid(x), 1.0 / (1.0 + (-xd).exp())), (simd::tanh(x), xd.tanh())] {
                let err = (f64::from(got) - want).abs();
                absolute = absolute.max(err);
                if want.abs() > 1e-3 {
                    relative = relative.max(err / want.abs());
                }
            }
        }
        assert!(relative < 5e-7 && absolute < 5e-7, "relative {relative:e}, absolute {absolute:e}");
        // The vectorised and the baseline builds of a pass give the same bits.
        let mut a: Vec<f32> = xs.iter().map(|x| x * 0.1).collect();
        let mut b = a.clone();
        simd::tanh_in_place_impl(&mut b);
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
            // SAFETY: the CPU has the features the function is compiled for.
            unsafe { simd::tanh_in_place_avx2(&mut a) };
            assert_eq!(
                a.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                b.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
            );
        }
    }
}
