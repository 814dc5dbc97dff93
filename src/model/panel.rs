//! D's trunk layers on weights kept in column panels, with Adam fused into the
//! weights' gradient.
//!
//! On the `gemm` crate a D (4) step spent 12 % of its time copying W into the
//! crate's panels (every product, every step: W changes at every step) and 8.5 % in
//! Adam's separate pass over the weights, their gradients and both moments, which
//! is memory-bound (../docs/benchmarks.md, "Where a D (4) trial's time goes"). Here
//! W is stored once in the layout the forward product reads, `k x 16` panels of 16
//! output columns each, and the three products of a step read it in place:
//!
//! - the forward `x W` as 6-row by 16-column register tiles, W's panel read in order;
//! - the input's gradient `dy W^T` as 4 x 3 blocks of dot products over the panels;
//! - the weights' gradient `x^T dy` as 6 x 16 tiles in W's own layout, each handed to
//!   Adam while it is in registers, so that the gradient is never written out and
//!   the moments stream through once, behind the multiply-adds.
//!
//! Adam, its moments and the clipping are element-wise, so they do not mind the
//! layout; the padding columns of the last panel have zero gradients and stay zero.

use super::mlp::AdamScalars;

/// Output columns per panel: two AVX registers of eight.
pub const PANEL: usize = 16;

/// Panels of a layer with `n` outputs.
pub fn panels(n: usize) -> usize {
    n.div_ceil(PANEL)
}

/// Floats of a `k x n` weight matrix in panels (the last one padded with zeros).
pub fn panel_len(k: usize, n: usize) -> usize {
    panels(n) * k * PANEL
}

/// Where W's (row `i`, column `j`) lies in the panel layout of a `k`-row matrix.
#[inline]
pub fn panel_index(k: usize, i: usize, j: usize) -> usize {
    (j / PANEL) * k * PANEL + i * PANEL + j % PANEL
}

/// A row-major `k x n` matrix into panels.
pub fn to_panels(w: &[f32], k: usize, n: usize) -> Vec<f32> {
    assert_eq!(w.len(), k * n);
    let mut out = vec![0.0; panel_len(k, n)];
    for i in 0..k {
        for j in 0..n {
            out[panel_index(k, i, j)] = w[i * n + j];
        }
    }
    out
}

/// Panels back into a row-major `k x n` matrix.
pub fn from_panels(p: &[f32], k: usize, n: usize) -> Vec<f32> {
    assert_eq!(p.len(), panel_len(k, n));
    let mut out = vec![0.0; k * n];
    for i in 0..k {
        for j in 0..n {
            out[i * n + j] = p[panel_index(k, i, j)];
        }
    }
    out
}

fn fast_path() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// `y (rows x n) = x (rows x k) W + b`, W in panels.
pub fn forward(
    y: &mut [f32],
    x: &[f32],
    w: &[f32],
    b: &[f32],
    (rows, k, n): (usize, usize, usize),
) {
    assert!(y.len() >= rows * n && x.len() >= rows * k && b.len() >= n);
    assert_eq!(w.len(), panel_len(k, n));
    #[cfg(target_arch = "x86_64")]
    if fast_path() {
        // SAFETY: AVX2 and FMA are present (checked); the asserts bound every index.
        unsafe { avx::forward(y, x, w, b, rows, k, n) };
        return;
    }
    for r in 0..rows {
        for j in 0..n {
            let mut s = b[j];
            for i in 0..k {
                s += x[r * k + i] * w[panel_index(k, i, j)];
            }
            y[r * n + j] = s;
        }
    }
}

/// `dy` (rows x n) copied into rows of `panels(n) * 16` floats, zero-padded.
pub fn pad_rows(out: &mut Vec<f32>, dy: &[f32], rows: usize, n: usize) {
    let ld = panels(n) * PANEL;
    out.clear();
    out.resize(rows * ld, 0.0);
    for (o, d) in out.chunks_exact_mut(ld).zip(dy.chunks_exact(n)).take(rows) {
        o[..n].copy_from_slice(d);
    }
}

/// `dx (rows x k) = dy W^T`, from W's transpose in panels (`panel_len(n, k)`).
pub fn input_gradient(dx: &mut [f32], dy: &[f32], wt: &[f32], (rows, k, n): (usize, usize, usize)) {
    forward_no_bias(dx, dy, wt, (rows, n, k));
}

/// [`forward`] without the bias.
fn forward_no_bias(y: &mut [f32], x: &[f32], w: &[f32], (rows, k, n): (usize, usize, usize)) {
    thread_local! {
        static ZERO: std::cell::RefCell<Vec<f32>> = const { std::cell::RefCell::new(Vec::new()) };
    }
    ZERO.with_borrow_mut(|z| {
        if z.len() < n {
            z.resize(n, 0.0);
        }
        forward(y, x, w, z, (rows, k, n));
    });
}

/// What to do with the weights' gradient. Both uses hold it in the layout of W's
/// transpose in panels (`panel_len(n, k)` floats, W's (i, j) at
/// `panel_index(n, j, i)`), which is where the gradient's tiles come out whole.
pub enum GradientUse<'a> {
    /// Write it here.
    Store(&'a mut [f32]),
    /// One Adam step on `w` (W's transpose in panels, the layer's master copy) with
    /// moments `m` and `v` in the same layout, then the clamp to `[-c, c]` when
    /// `clip` is given, then the new weights into `forward` (W in panels, what
    /// [`forward`] reads) when given.
    Adam {
        k: AdamScalars,
        w: &'a mut [f32],
        m: &'a mut [f32],
        v: &'a mut [f32],
        clip: Option<f32>,
        forward: Option<&'a mut [f32]>,
    },
}

/// The weights' gradient `x^T dy` (k x n) from `x` (rows x k) and `dy` (rows x n),
/// stored or applied as `use_`; `scratch` keeps two buffers across calls.
pub fn weight_gradient(
    use_: GradientUse<'_>,
    x: &[f32],
    dy: &[f32],
    (rows, k, n): (usize, usize, usize),
    scratch: &mut (Vec<f32>, Vec<f32>),
) {
    let len = panel_len(n, k);
    assert!(x.len() >= rows * k && dy.len() >= rows * n);
    match &use_ {
        GradientUse::Store(g) => assert!(g.len() >= len),
        GradientUse::Adam {
            w, m, v, forward, ..
        } => {
            assert!(w.len() >= len && m.len() >= len && v.len() >= len);
            assert!(forward.as_ref().is_none_or(|f| f.len() >= panel_len(k, n)));
        }
    }
    // x with its rows padded to whole panels of 16 inputs, and dy's columns in
    // strips of STRIP: strip t holds dy[r][t * STRIP + c] at (t * rows + r) * STRIP
    // + c, zero past n.
    let (xp, dys) = scratch;
    pad_rows(xp, x, rows, k);
    let strips = n.div_ceil(STRIP);
    dys.clear();
    dys.resize(strips * rows * STRIP, 0.0);
    for r in 0..rows {
        for (j, &v) in dy[r * n..(r + 1) * n].iter().enumerate() {
            dys[((j / STRIP) * rows + r) * STRIP + j % STRIP] = v;
        }
    }
    #[cfg(target_arch = "x86_64")]
    if fast_path() {
        // SAFETY: as in `forward`.
        unsafe { avx::weight_gradient(use_, xp, dys, rows, k, n) };
        return;
    }
    let mut use_ = use_;
    let ld = panels(k) * PANEL;
    for i in 0..k {
        for j in 0..n {
            let mut g = 0.0;
            for r in 0..rows {
                g += xp[r * ld + i] * dys[((j / STRIP) * rows + r) * STRIP + j % STRIP];
            }
            apply_one(&mut use_, (k, n), (i, j), g);
        }
    }
    // The padding of the transposed layout: zero gradients.
    if let GradientUse::Store(g) = &mut use_ {
        for j in 0..n {
            for i in k..panels(k) * PANEL {
                g[panel_index(n, j, i)] = 0.0;
            }
        }
    }
}

/// Output columns per tile of the weights' gradient.
const STRIP: usize = 4;

/// One element of the gradient (W's row and column `(i, j)`) to its use, in scalar
/// code with the same operations as the vector path.
#[inline(always)]
fn apply_one(use_: &mut GradientUse<'_>, (k, n): (usize, usize), (i, j): (usize, usize), g: f32) {
    let at = panel_index(n, j, i);
    match use_ {
        GradientUse::Store(out) => out[at] = g,
        GradientUse::Adam {
            k: ks,
            w,
            m,
            v,
            clip,
            forward,
        } => {
            super::mlp::adam_update(
                *ks,
                &mut w[at..at + 1],
                &[g],
                &mut m[at..at + 1],
                &mut v[at..at + 1],
            );
            if let Some(c) = *clip {
                w[at] = w[at].clamp(-c, c);
            }
            if let Some(f) = forward {
                f[panel_index(k, i, j)] = w[at];
            }
        }
    }
}

mod avx {

    #[cfg(target_arch = "x86_64")]
    pub use imp::*;

    #[cfg(target_arch = "x86_64")]
    mod imp {
        use super::super::{GradientUse, PANEL, STRIP, apply_one, panels};
        use std::arch::x86_64::*;

        /// One 6 x 16 (or fewer rows) tile of `x W + b`: `x` at its first row, `w` at
        /// the panel, `out` R rows of 16.
        #[inline(always)]
        unsafe fn forward_tile<const R: usize>(
            x: *const f32,
            k: usize,
            w: *const f32,
            bias: &[f32; PANEL],
            out: &mut [[f32; PANEL]; 6],
        ) {
            unsafe {
                let b0 = _mm256_loadu_ps(bias.as_ptr());
                let b1 = _mm256_loadu_ps(bias.as_ptr().add(8));
                let mut a0 = [b0; R];
                let mut a1 = [b1; R];
                for i in 0..k {
                    let w0 = _mm256_loadu_ps(w.add(i * PANEL));
                    let w1 = _mm256_loadu_ps(w.add(i * PANEL + 8));
                    for r in 0..R {
                        let xb = _mm256_broadcast_ss(&*x.add(r * k + i));
                        a0[r] = _mm256_fmadd_ps(xb, w0, a0[r]);
                        a1[r] = _mm256_fmadd_ps(xb, w1, a1[r]);
                    }
                }
                for r in 0..R {
                    _mm256_storeu_ps(out[r].as_mut_ptr(), a0[r]);
                    _mm256_storeu_ps(out[r].as_mut_ptr().add(8), a1[r]);
                }
            }
        }

        #[target_feature(enable = "avx2,fma")]
        pub unsafe fn forward(
            y: &mut [f32],
            x: &[f32],
            w: &[f32],
            b: &[f32],
            rows: usize,
            k: usize,
            n: usize,
        ) {
            let mut out = [[0.0f32; PANEL]; 6];
            for p in 0..panels(n) {
                let c0 = p * PANEL;
                let cols = (n - c0).min(PANEL);
                let mut bias = [0.0f32; PANEL];
                bias[..cols].copy_from_slice(&b[c0..c0 + cols]);
                let wp = w[p * k * PANEL..].as_ptr();
                let mut r0 = 0;
                while r0 < rows {
                    let mr = (rows - r0).min(6);
                    let xp = x[r0 * k..].as_ptr();
                    // SAFETY: rows r0..r0 + mr of x and the panel's k rows exist.
                    unsafe {
                        match mr {
                            6 => forward_tile::<6>(xp, k, wp, &bias, &mut out),
                            5 => forward_tile::<5>(xp, k, wp, &bias, &mut out),
                            4 => forward_tile::<4>(xp, k, wp, &bias, &mut out),
                            3 => forward_tile::<3>(xp, k, wp, &bias, &mut out),
                            2 => forward_tile::<2>(xp, k, wp, &bias, &mut out),
                            _ => forward_tile::<1>(xp, k, wp, &bias, &mut out),
                        }
                    }
                    for (r, o) in out.iter().enumerate().take(mr) {
                        let at = (r0 + r) * n + c0;
                        y[at..at + cols].copy_from_slice(&o[..cols]);
                    }
                    r0 += mr;
                }
            }
        }

        /// Tiles of 16 inputs by STRIP outputs of the weights' gradient, computed
        /// as the forward tiles are (a vector along the inputs, a broadcast per
        /// output) and used while in registers: stored, or one Adam step with the
        /// same IEEE operations as `mlp::adam_update` (so the same bits), the clamp,
        /// and the new weights transposed into the forward layout.
        #[target_feature(enable = "avx2,fma")]
        pub unsafe fn weight_gradient(
            mut use_: GradientUse<'_>,
            xp: &[f32],
            dys: &[f32],
            rows: usize,
            k: usize,
            n: usize,
        ) {
            let ld = panels(k) * PANEL;
            for q in 0..panels(k) {
                let i0 = q * PANEL;
                let kr = (k - i0).min(PANEL);
                for t in 0..n.div_ceil(STRIP) {
                    let j0 = t * STRIP;
                    let cols = (n - j0).min(STRIP);
                    // SAFETY: x's padded rows have columns i0..i0 + 16; strip t has
                    // rows x STRIP floats; rows j0..j0 + cols of panel q exist in the
                    // transposed layout, and rows i0..i0 + kr of the forward one.
                    unsafe {
                        let x = xp.as_ptr().add(i0);
                        let d = dys.as_ptr().add(t * rows * STRIP);
                        let mut a0 = [_mm256_setzero_ps(); STRIP];
                        let mut a1 = [_mm256_setzero_ps(); STRIP];
                        for r in 0..rows {
                            let x0 = _mm256_loadu_ps(x.add(r * ld));
                            let x1 = _mm256_loadu_ps(x.add(r * ld + 8));
                            for c in 0..STRIP {
                                let db = _mm256_broadcast_ss(&*d.add(r * STRIP + c));
                                a0[c] = _mm256_fmadd_ps(db, x0, a0[c]);
                                a1[c] = _mm256_fmadd_ps(db, x1, a1[c]);
                            }
                        }
                        // Row j of panel q in the transposed layout.
                        let base = q * n * PANEL + j0 * PANEL;
                        if cols < STRIP {
                            let mut tile = [[0.0f32; PANEL]; STRIP];
                            for c in 0..STRIP {
                                _mm256_storeu_ps(tile[c].as_mut_ptr(), a0[c]);
                                _mm256_storeu_ps(tile[c].as_mut_ptr().add(8), a1[c]);
                            }
                            for (c, row) in tile.iter().enumerate().take(cols) {
                                for (o, &g) in row.iter().enumerate().take(kr) {
                                    apply_one(&mut use_, (k, n), (i0 + o, j0 + c), g);
                                }
                                if let GradientUse::Store(out) = &mut use_ {
                                    let at = base + c * PANEL;
                                    out[at + kr..at + PANEL].fill(0.0);
                                }
                            }
                            continue;
                        }
                        match &mut use_ {
                            GradientUse::Store(g) => {
                                for c in 0..STRIP {
                                    let at = g.as_mut_ptr().add(base + c * PANEL);
                                    _mm256_storeu_ps(at, a0[c]);
                                    _mm256_storeu_ps(at.add(8), a1[c]);
                                }
                            }
                            GradientUse::Adam {
                                k: ks,
                                w,
                                m,
                                v,
                                clip,
                                forward,
                            } => {
                                let b1 = _mm256_set1_ps(ks.b1);
                                let ob1 = _mm256_set1_ps(ks.ob1);
                                let b2 = _mm256_set1_ps(ks.b2);
                                let ob2 = _mm256_set1_ps(ks.ob2);
                                let eps = _mm256_set1_ps(ks.eps);
                                let step = _mm256_set1_ps(ks.step);
                                let mut update = |at: usize, g: __m256| -> __m256 {
                                    let (pw, pm, pv) = (
                                        w.as_mut_ptr().add(at),
                                        m.as_mut_ptr().add(at),
                                        v.as_mut_ptr().add(at),
                                    );
                                    let mm = _mm256_add_ps(
                                        _mm256_mul_ps(_mm256_loadu_ps(pm), b1),
                                        _mm256_mul_ps(g, ob1),
                                    );
                                    let vv = _mm256_add_ps(
                                        _mm256_mul_ps(_mm256_loadu_ps(pv), b2),
                                        _mm256_mul_ps(_mm256_mul_ps(g, g), ob2),
                                    );
                                    let denom = _mm256_add_ps(_mm256_sqrt_ps(vv), eps);
                                    let mut ww = _mm256_sub_ps(
                                        _mm256_loadu_ps(pw),
                                        _mm256_mul_ps(_mm256_div_ps(mm, denom), step),
                                    );
                                    if let Some(c) = *clip {
                                        // min(c, x) then max(-c, .): a NaN stays NaN,
                                        // as f32::clamp leaves it.
                                        ww = _mm256_max_ps(
                                            _mm256_set1_ps(-c),
                                            _mm256_min_ps(_mm256_set1_ps(c), ww),
                                        );
                                    }
                                    _mm256_storeu_ps(pm, mm);
                                    _mm256_storeu_ps(pv, vv);
                                    _mm256_storeu_ps(pw, ww);
                                    ww
                                };
                                let mut lo = [_mm256_setzero_ps(); STRIP];
                                let mut hi = [_mm256_setzero_ps(); STRIP];
                                for c in 0..STRIP {
                                    lo[c] = update(base + c * PANEL, a0[c]);
                                    hi[c] = update(base + c * PANEL + 8, a1[c]);
                                }
                                if let Some(f) = forward {
                                    // Rows i0.. of panel j0 / 16 in the forward layout,
                                    // at column j0 % 16: four outputs per input.
                                    let fb = (j0 / PANEL) * k * PANEL + i0 * PANEL + j0 % PANEL;
                                    let fp = f.as_mut_ptr().add(fb);
                                    for (half, r) in [lo, hi].iter().enumerate() {
                                        let t0 = _mm256_unpacklo_ps(r[0], r[1]);
                                        let t1 = _mm256_unpackhi_ps(r[0], r[1]);
                                        let t2 = _mm256_unpacklo_ps(r[2], r[3]);
                                        let t3 = _mm256_unpackhi_ps(r[2], r[3]);
                                        // u[e] holds inputs e (low half) and e + 4
                                        // (high half) of the four outputs.
                                        let u = [
                                            _mm256_shuffle_ps::<0x44>(t0, t2),
                                            _mm256_shuffle_ps::<0xEE>(t0, t2),
                                            _mm256_shuffle_ps::<0x44>(t1, t3),
                                            _mm256_shuffle_ps::<0xEE>(t1, t3),
                                        ];
                                        for (e, ue) in u.iter().enumerate() {
                                            let ia = half * 8 + e;
                                            let ib = ia + 4;
                                            if ia < kr {
                                                _mm_storeu_ps(
                                                    fp.add(ia * PANEL),
                                                    _mm256_castps256_ps128(*ue),
                                                );
                                            }
                                            if ib < kr {
                                                _mm_storeu_ps(
                                                    fp.add(ib * PANEL),
                                                    _mm256_extractf128_ps::<1>(*ue),
                                                );
                                            }
                                        }
                                    }
                                }
                            }
                        }
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn random(n: usize, seed: u64) -> Vec<f32> {
        let mut rng = crate::rng::Rng::for_stream(seed, &[0x51]);
        (0..n).map(|_| rng.normal() as f32).collect()
    }

    fn close(a: &[f32], b: &[f32], tol: f32, what: &str) {
        assert_eq!(a.len(), b.len(), "{what}: lengths");
        for (i, (x, y)) in a.iter().zip(b).enumerate() {
            assert!(
                (x - y).abs() <= tol * (1.0 + y.abs()),
                "{what}[{i}]: {x} against {y}"
            );
        }
    }

    /// Shapes with every edge: rows and inputs not multiples of the tiles, outputs
    /// not a multiple of 16, a single row, a single input.
    const SHAPES: [(usize, usize, usize); 6] = [
        (13, 30, 37),
        (6, 16, 16),
        (1, 7, 5),
        (50, 100, 200),
        (9, 1, 33),
        (100, 23, 1000),
    ];

    #[test]
    fn panels_round_trip() {
        let (k, n) = (7, 37);
        let w = random(k * n, 1);
        let p = to_panels(&w, k, n);
        assert_eq!(p.len(), 7 * 16 * 3);
        assert_eq!(from_panels(&p, k, n), w);
        assert_eq!(p[panel_index(k, 3, 20)], w[3 * n + 20]);
        // The padding columns are zero.
        assert_eq!(p[panel_index(k, 6, 47)], 0.0);
    }

    fn transpose(w: &[f32], k: usize, n: usize) -> Vec<f32> {
        let mut t = vec![0.0; k * n];
        for i in 0..k {
            for j in 0..n {
                t[j * k + i] = w[i * n + j];
            }
        }
        t
    }

    #[test]
    fn the_three_products_equal_the_plain_ones() {
        for (s, &(rows, k, n)) in SHAPES.iter().enumerate() {
            let x = random(rows * k, 10 + s as u64);
            let w = random(k * n, 20 + s as u64);
            let b = random(n, 30 + s as u64);
            let dy = random(rows * n, 40 + s as u64);
            let wp = to_panels(&w, k, n);
            let wt = to_panels(&transpose(&w, k, n), n, k);
            let mut y = vec![0.0; rows * n];
            forward(&mut y, &x, &wp, &b, (rows, k, n));
            let mut want = vec![0.0; rows * n];
            for r in 0..rows {
                for j in 0..n {
                    let mut acc = f64::from(b[j]);
                    for i in 0..k {
                        acc += f64::from(x[r * k + i]) * f64::from(w[i * n + j]);
                    }
                    want[r * n + j] = acc as f32;
                }
            }
            close(&y, &want, 1e-4, "x W + b");

            let mut dx = vec![f32::NAN; rows * k];
            input_gradient(&mut dx, &dy, &wt, (rows, k, n));
            let mut want = vec![0.0; rows * k];
            for r in 0..rows {
                for i in 0..k {
                    let mut acc = 0.0f64;
                    for j in 0..n {
                        acc += f64::from(dy[r * n + j]) * f64::from(w[i * n + j]);
                    }
                    want[r * k + i] = acc as f32;
                }
            }
            close(&dx, &want, 1e-4, "dy W^T");

            let mut g = vec![f32::NAN; panel_len(n, k)];
            let mut scratch = (Vec::new(), Vec::new());
            weight_gradient(
                GradientUse::Store(&mut g),
                &x,
                &dy,
                (rows, k, n),
                &mut scratch,
            );
            let mut want = vec![0.0; k * n];
            for i in 0..k {
                for j in 0..n {
                    let mut acc = 0.0f64;
                    for r in 0..rows {
                        acc += f64::from(x[r * k + i]) * f64::from(dy[r * n + j]);
                    }
                    want[i * n + j] = acc as f32;
                }
            }
            // Every float of the panels is written, the padding with zeros.
            assert!(g.iter().all(|v| v.is_finite()), "{rows} x {k} x {n}");
            close(
                &from_panels(&g, n, k),
                &transpose(&want, k, n),
                1e-4,
                "x^T dy",
            );
            for i in k..panels(k) * PANEL {
                assert_eq!(g[panel_index(n, 0, i)], 0.0);
            }
        }
    }

    #[test]
    fn the_fused_adam_step_equals_the_gradient_then_adam() {
        // Inputs and outputs that leave partial tiles on both sides.
        for (rows, k, n) in [(17, 40, 37), (9, 21, 6), (100, 200, 400)] {
            let mut cfg = super::super::mlp::AdamConfig::new(1e-3, 0.5, 0.999);
            let x = random(rows * k, 3);
            let w0 = random(k * n, 4);
            let wt0 = to_panels(&transpose(&w0, k, n), n, k);
            let len = wt0.len();
            let (mut w1, mut m1, mut v1) = (wt0.clone(), vec![0.0; len], vec![0.0; len]);
            let (mut w2, mut m2, mut v2) = (wt0.clone(), vec![0.0; len], vec![0.0; len]);
            let mut fw = vec![f32::NAN; panel_len(k, n)];
            let (mut scratch, mut g) = ((Vec::new(), Vec::new()), vec![0.0; len]);
            for step in 0..3 {
                let dy = random(rows * n, 5 + step);
                let ks = cfg.next_scalars();
                weight_gradient(
                    GradientUse::Store(&mut g),
                    &x,
                    &dy,
                    (rows, k, n),
                    &mut scratch,
                );
                super::super::mlp::adam_update(ks, &mut w1, &g, &mut m1, &mut v1);
                for v in &mut w1 {
                    *v = v.clamp(-0.3, 0.3);
                }
                let use_ = GradientUse::Adam {
                    k: ks,
                    w: &mut w2,
                    m: &mut m2,
                    v: &mut v2,
                    clip: Some(0.3),
                    forward: Some(&mut fw),
                };
                weight_gradient(use_, &x, &dy, (rows, k, n), &mut scratch);
                // The same gradient bits, the same update: the same weights.
                assert_eq!(w1, w2, "{k} x {n}, step {step}");
                assert_eq!((&m1, &v1), (&m2, &v2), "{k} x {n}, step {step}");
                // The forward layout follows the new weights.
                let rows_w = transpose(&from_panels(&w2, n, k), n, k);
                assert_eq!(from_panels(&fw, k, n), rows_w, "{k} x {n}, step {step}");
            }
            // The padding stays zero.
            for i in k..panels(k) * PANEL {
                assert_eq!(w2[panel_index(n, n - 1, i)], 0.0);
            }
        }
    }
}
