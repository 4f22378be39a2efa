//! [`HalfMatrix`]: a read-only copy of an `f32` matrix in IEEE half precision (`f16`),
//! for the products that bound the online encoder's latency, `W_h h` and `W_i x`, a
//! single row times a matrix that does not fit in L1.
//!
//! That product streams the whole matrix from L2 once per GRU step, so its time is the
//! matrix's bytes over the cache's bandwidth (measured here: 786 KB, `K1 = 256`, in
//! ~10.6 µs, ~74 GB/s, whatever the kernel). Half the bytes make it faster where the
//! processor converts `f16` to `f32` in hardware while it multiplies: with AVX-512 (16
//! halves per `vcvtph2ps`, through pulp's safe intrinsics) the product takes ~6.5 µs; with
//! AVX2, FMA and F16C (8 halves per `vcvtph2ps`), the module's `avx2` kernel does the same on
//! 256-bit vectors. Elsewhere [`HalfMatrix::row_times`] converts element by element,
//! correct but several times slower than `f32`: [`HalfMatrix::has_fast_kernel`] says
//! which.
//!
//! pulp has no F16C wrappers, so that kernel is a `#[target_feature]` function
//! over `std::arch`'s intrinsics (safe inside it); the one `unsafe` is its call, made only
//! after the three features are detected at run time.
//!
//! Rounding each weight to `f16` (11 significant bits) changes it by at most 2⁻¹²
//! relative, or 2⁻²⁵ absolute below f16's normal range (|w| < 2⁻¹⁴), so a product changes
//! by at most 2⁻¹² · Σ|x_k w_kj| + 2⁻²⁵ · Σ|x_k| (the accumulation stays `f32`).

use deer_core::{Error, Result};
use half::f16;

/// The largest magnitude an `f16` holds.
const F16_MAX: f32 = 65504.0;

/// Columns per panel: one 512-bit vector of `f32`.
const PANEL: usize = 16;

/// Panels per product step.
const GROUP: usize = 4;

/// A `rows × cols` matrix stored as `f16`, in column panels: the matrix's columns in
/// groups of 16 (the last one zero-padded), each panel's rows one after the other.
/// A product then reads each panel front to back and keeps its 16 sums in a register,
/// storing each output once.
#[derive(Clone, Debug, PartialEq)]
pub struct HalfMatrix {
    /// `[panel][row][PANEL]` as `f16` bits.
    panels: Vec<[u16; PANEL]>,
    rows: usize,
    cols: usize,
}

impl HalfMatrix {
    /// The row-major `rows × cols` matrix `values`, each value rounded to the nearest
    /// `f16`; `what` names it in errors.
    ///
    /// # Errors
    /// If `values` does not hold `rows · cols` values, or a value is not finite or beyond
    /// `f16`'s range (±65504), which would become infinite.
    pub fn new(what: &str, values: &[f32], rows: usize, cols: usize) -> Result<Self> {
        if rows.checked_mul(cols) != Some(values.len()) {
            return Err(Error::Other(format!(
                "{what}: {} values are not a {rows}×{cols} matrix",
                values.len()
            )));
        }
        if let Some((i, v)) = values
            .iter()
            .enumerate()
            .find(|(_, v)| !v.is_finite() || v.abs() > F16_MAX)
        {
            return Err(Error::Other(format!(
                "{what}: value {v} (row {}, column {}) does not fit in half precision \
                 (largest ±65504)",
                i / cols.max(1),
                i % cols.max(1)
            )));
        }
        let mut panels = vec![[0u16; PANEL]; cols.div_ceil(PANEL) * rows];
        for (k, row) in values.chunks_exact(cols.max(1)).enumerate() {
            for (j, &v) in row.iter().enumerate() {
                panels[(j / PANEL) * rows + k][j % PANEL] = f16::from_f32(v).to_bits();
            }
        }
        Ok(Self { panels, rows, cols })
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Number of columns.
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// Whether this processor has the hardware conversion that makes
    /// [`HalfMatrix::row_times`] faster than the `f32` product (AVX-512, or AVX2 with FMA
    /// and F16C).
    pub fn has_fast_kernel() -> bool {
        fast::available() || avx2::available()
    }

    /// `dst = bias + x · M` (`x`: `rows` values, `dst` and `bias`: `cols` values),
    /// accumulated in `f32`.
    ///
    /// # Panics
    /// If a slice's length differs from the matrix's shape.
    pub fn row_times(&self, dst: &mut [f32], x: &[f32], bias: &[f32]) {
        assert_eq!(x.len(), self.rows, "HalfMatrix::row_times: x's length");
        assert_eq!(dst.len(), self.cols, "HalfMatrix::row_times: dst's length");
        assert_eq!(
            bias.len(),
            self.cols,
            "HalfMatrix::row_times: bias's length"
        );
        if self.rows == 0 {
            dst.copy_from_slice(bias);
            return;
        }
        // Which kernels this processor has, asked once per product: without AVX-512,
        // pulp's check for it (~15 feature tests) ran for every group of panels before
        // the AVX2 kernel's turn.
        let (fast, avx2) = (fast::available(), avx2::available());
        // Four panels at a time (64 columns): each x[k] is broadcast once for all four.
        let group = GROUP * self.rows;
        let outputs = dst
            .chunks_mut(GROUP * PANEL)
            .zip(bias.chunks(GROUP * PANEL));
        for (panels, (out, b)) in self.panels.chunks(group).zip(outputs) {
            let mut sums = [[0.0f32; PANEL]; GROUP];
            for (s, b) in sums.as_flattened_mut().iter_mut().zip(b) {
                *s = *b;
            }
            let done = (fast && fast::accumulate(&mut sums, x, panels))
                || (avx2 && avx2::accumulate(&mut sums, x, panels));
            if !done {
                accumulate_portable(&mut sums, x, panels);
            }
            out.copy_from_slice(&sums.as_flattened()[..out.len()]);
        }
    }
}

/// `sums[p] += Σ_k x[k] · panel_p[k]`, element by element (no hardware conversion).
fn accumulate_portable(sums: &mut [[f32; PANEL]; GROUP], x: &[f32], panels: &[[u16; PANEL]]) {
    for (p, panel) in panels.chunks_exact(x.len().max(1)).enumerate() {
        for (w, &xk) in panel.iter().zip(x) {
            for (s, &h) in sums[p].iter_mut().zip(w) {
                *s += xk * f16::from_bits(h).to_f32();
            }
        }
    }
}

/// The product's kernel for processors with AVX2, FMA and F16C but no AVX-512 (AMD Zen,
/// Intel before Skylake-X and its client parts): each 16-column panel row is two 8-half
/// conversions and two FMAs on 256-bit vectors.
#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::{GROUP, PANEL};
    use std::arch::x86_64::{__m128i, __m256, _mm256_cvtph_ps, _mm256_fmadd_ps, _mm256_set1_ps};

    /// Whether AVX2, FMA and F16C are all there.
    pub(super) fn available() -> bool {
        std::is_x86_feature_detected!("avx2")
            && std::is_x86_feature_detected!("fma")
            && std::is_x86_feature_detected!("f16c")
    }

    /// `sums[p] += Σ_k x[k] · panel_p[k]` for the panels in `panels` (each `x.len()`
    /// rows) with AVX2, FMA and F16C; `false` (nothing done) without them.
    pub(super) fn accumulate(
        sums: &mut [[f32; PANEL]; GROUP],
        x: &[f32],
        panels: &[[u16; PANEL]],
    ) -> bool {
        if !available() {
            return false;
        }
        // SAFETY: the kernel only needs the features it enables, and `available` has just
        // detected all three on this processor; it reads and writes through slices only.
        #[allow(unsafe_code)]
        unsafe {
            kernel(sums, x, panels);
        }
        true
    }

    /// A panel row's 16 halves as two vectors of 8 `f32`.
    #[target_feature(enable = "avx2,fma,f16c")]
    #[inline]
    fn widen(w: &[u16; PANEL]) -> [__m256; 2] {
        let halves: [[u16; 8]; 2] = pulp::cast(*w);
        let lo: __m128i = pulp::cast(halves[0]);
        let hi: __m128i = pulp::cast(halves[1]);
        [_mm256_cvtph_ps(lo), _mm256_cvtph_ps(hi)]
    }

    #[target_feature(enable = "avx2,fma,f16c")]
    fn kernel(sums: &mut [[f32; PANEL]; GROUP], x: &[f32], panels: &[[u16; PANEL]]) {
        let n = x.len();
        if n > 0 && panels.len() == GROUP * n {
            // Four panels at once: eight independent FMA chains, each x[k] broadcast once.
            let (p0, rest) = panels.split_at(n);
            let (p1, rest) = rest.split_at(n);
            let (p2, p3) = rest.split_at(n);
            let mut acc: [[__m256; 2]; GROUP] = sums.map(pulp::cast);
            for ((((w0, w1), w2), w3), &xk) in p0.iter().zip(p1).zip(p2).zip(p3).zip(x) {
                let xv = _mm256_set1_ps(xk);
                for (a, w) in acc.iter_mut().zip([w0, w1, w2, w3]) {
                    let [lo, hi] = widen(w);
                    a[0] = _mm256_fmadd_ps(xv, lo, a[0]);
                    a[1] = _mm256_fmadd_ps(xv, hi, a[1]);
                }
            }
            *sums = acc.map(pulp::cast);
        } else {
            for (s, panel) in sums.iter_mut().zip(panels.chunks_exact(n.max(1))) {
                let mut acc: [__m256; 2] = pulp::cast(*s);
                for (w, &xk) in panel.iter().zip(x) {
                    let xv = _mm256_set1_ps(xk);
                    let [lo, hi] = widen(w);
                    acc[0] = _mm256_fmadd_ps(xv, lo, acc[0]);
                    acc[1] = _mm256_fmadd_ps(xv, hi, acc[1]);
                }
                *s = pulp::cast(acc);
            }
        }
    }
}

#[cfg(not(target_arch = "x86_64"))]
mod avx2 {
    use super::{GROUP, PANEL};

    /// No AVX2 off x86_64.
    pub(super) fn available() -> bool {
        false
    }

    /// Nothing done: the element-wise loop runs.
    pub(super) fn accumulate(_: &mut [[f32; PANEL]; GROUP], _: &[f32], _: &[[u16; PANEL]]) -> bool {
        false
    }
}

#[cfg(target_arch = "x86_64")]
mod fast {
    use super::{GROUP, PANEL};
    use pulp::x86::V4;
    use std::arch::x86_64::__m512;

    /// Whether AVX-512 is there.
    pub(super) fn available() -> bool {
        V4::try_new().is_some()
    }

    /// `sums[p] += Σ_k x[k] · panel_p[k]` for the (up to [`GROUP`]) panels in `panels`
    /// (each `x.len()` rows) with AVX-512; `false` (nothing done) without it.
    pub(super) fn accumulate(
        sums: &mut [[f32; PANEL]; GROUP],
        x: &[f32],
        panels: &[[u16; PANEL]],
    ) -> bool {
        let Some(simd) = V4::try_new() else {
            return false;
        };
        if panels.len() == GROUP * x.len() {
            simd.vectorize(Group {
                simd,
                sums,
                x,
                panels,
            });
        } else {
            for (s, panel) in sums.iter_mut().zip(panels.chunks_exact(x.len().max(1))) {
                simd.vectorize(Single {
                    simd,
                    sums: s,
                    x,
                    panel,
                });
            }
        }
        true
    }

    /// Four whole panels.
    struct Group<'a> {
        simd: V4,
        sums: &'a mut [[f32; PANEL]; GROUP],
        x: &'a [f32],
        panels: &'a [[u16; PANEL]],
    }

    impl pulp::NullaryFnOnce for Group<'_> {
        type Output = ();

        #[inline(always)]
        fn call(self) {
            let Group {
                simd,
                sums,
                x,
                panels,
            } = self;
            let f = simd.avx512f;
            let convert = |h: &[u16; PANEL]| f._mm512_cvtph_ps(pulp::cast(*h));
            let n = x.len();
            let (p0, rest) = panels.split_at(n);
            let (p1, rest) = rest.split_at(n);
            let (p2, p3) = rest.split_at(n);
            let mut acc: [__m512; GROUP] = sums.map(pulp::cast);
            let rows = p0.iter().zip(p1).zip(p2).zip(p3).zip(x);
            for ((((w0, w1), w2), w3), &xk) in rows {
                let xv = f._mm512_set1_ps(xk);
                acc[0] = f._mm512_fmadd_ps(xv, convert(w0), acc[0]);
                acc[1] = f._mm512_fmadd_ps(xv, convert(w1), acc[1]);
                acc[2] = f._mm512_fmadd_ps(xv, convert(w2), acc[2]);
                acc[3] = f._mm512_fmadd_ps(xv, convert(w3), acc[3]);
            }
            *sums = acc.map(pulp::cast);
        }
    }

    /// One panel (the last group's, when it has fewer than four).
    struct Single<'a> {
        simd: V4,
        sums: &'a mut [f32; PANEL],
        x: &'a [f32],
        panel: &'a [[u16; PANEL]],
    }

    impl pulp::NullaryFnOnce for Single<'_> {
        type Output = ();

        #[inline(always)]
        fn call(self) {
            let Single {
                simd,
                sums,
                x,
                panel,
            } = self;
            let f = simd.avx512f;
            let mut acc: __m512 = pulp::cast(*sums);
            for (w, &xk) in panel.iter().zip(x) {
                let w = f._mm512_cvtph_ps(pulp::cast(*w));
                acc = f._mm512_fmadd_ps(f._mm512_set1_ps(xk), w, acc);
            }
            *sums = pulp::cast(acc);
        }
    }
}

#[cfg(not(target_arch = "x86_64"))]
mod fast {
    use super::{GROUP, PANEL};

    /// No fast kernel off x86_64.
    pub(super) fn available() -> bool {
        false
    }

    /// Nothing done: the element-wise loop runs.
    pub(super) fn accumulate(_: &mut [[f32; PANEL]; GROUP], _: &[f32], _: &[[u16; PANEL]]) -> bool {
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(len: usize, scale: f32) -> Vec<f32> {
        (0..len)
            .map(|i| ((i as f32 * 0.37).sin() + 0.3 * (i as f32 * 1.7).cos()) * scale)
            .collect()
    }

    /// `bias + x · M` in f64 over the f16-rounded weights, and the bound
    /// `Σ|x_k w_kj|` per column.
    fn reference(m: &HalfMatrix, x: &[f32], bias: &[f32]) -> (Vec<f64>, Vec<f64>) {
        let n = m.cols;
        let mut out: Vec<f64> = bias.iter().map(|&b| f64::from(b)).collect();
        let mut mass = vec![0.0; n];
        for (k, &xk) in x.iter().enumerate() {
            for j in 0..n {
                let w = f64::from(
                    f16::from_bits(m.panels[(j / PANEL) * m.rows + k][j % PANEL]).to_f32(),
                );
                out[j] += f64::from(xk) * w;
                mass[j] += (f64::from(xk) * w).abs();
            }
        }
        (out, mass)
    }

    #[test]
    fn the_product_matches_the_rounded_weights_at_every_shape() {
        // Shapes with and without whole 16-column panels and 4-row groups, a short last
        // group of panels after a whole one (80 columns), and no rows.
        for (rows, cols) in [
            (256, 768),
            (7, 33),
            (4, 16),
            (1, 5),
            (5, 48),
            (3, 0),
            (3, 80),
            (0, 20),
        ] {
            let values = sample(rows * cols, 0.06);
            let m = HalfMatrix::new("w", &values, rows, cols).unwrap();
            let x = sample(rows, 1.0);
            let bias = sample(cols, 0.1);
            let mut dst = vec![f32::NAN; cols];
            m.row_times(&mut dst, &x, &bias);
            let (expected, mass) = reference(&m, &x, &bias);
            for j in 0..cols {
                let tol = 1e-6 * (mass[j] + 1.0);
                assert!(
                    (f64::from(dst[j]) - expected[j]).abs() <= tol,
                    "{rows}×{cols}, column {j}: {} vs {}",
                    dst[j],
                    expected[j]
                );
            }
        }
    }

    #[test]
    fn the_hardware_kernels_agree_with_the_element_wise_loop() {
        for (rows, cols) in [(256, 768), (7, 33), (3, 80)] {
            let m = HalfMatrix::new("w", &sample(rows * cols, 0.06), rows, cols).unwrap();
            let x = sample(rows, 1.0);
            let group = GROUP * rows;
            for panels in m.panels.chunks(group) {
                let mut portable = [[0.25f32; PANEL]; GROUP];
                let (mut wide, mut narrow) = (portable, portable);
                accumulate_portable(&mut portable, &x, panels);
                let ran = [
                    fast::accumulate(&mut wide, &x, panels),
                    avx2::accumulate(&mut narrow, &x, panels),
                ];
                for (kernel, (ran, sums)) in ["avx512", "avx2"]
                    .iter()
                    .zip(ran.iter().zip([wide, narrow]))
                {
                    if !ran {
                        continue;
                    }
                    for (a, b) in sums.as_flattened().iter().zip(portable.as_flattened()) {
                        assert!(
                            (a - b).abs() <= 1e-5 * (1.0 + b.abs()),
                            "{kernel} {rows}×{cols}: {a} vs {b}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn rounding_stays_within_half_precision_of_the_f32_product() {
        let (rows, cols) = (256, 768);
        let values = sample(rows * cols, 0.0625);
        let m = HalfMatrix::new("w", &values, rows, cols).unwrap();
        let x = sample(rows, 1.0);
        let bias = vec![0.0; cols];
        let mut dst = vec![0.0; cols];
        m.row_times(&mut dst, &x, &bias);
        for j in 0..cols {
            let exact: f64 = (0..rows)
                .map(|k| f64::from(x[k]) * f64::from(values[k * cols + j]))
                .sum();
            let mass: f64 = (0..rows)
                .map(|k| (f64::from(x[k]) * f64::from(values[k * cols + j])).abs())
                .sum();
            let bound = mass * 2f64.powi(-11) + 1e-6;
            assert!((f64::from(dst[j]) - exact).abs() <= bound, "column {j}");
        }
    }

    #[test]
    fn values_half_precision_cannot_hold_are_refused_by_name() {
        for bad in [f32::NAN, f32::INFINITY, 70000.0, -1e6] {
            let err = HalfMatrix::new("encoder_gru.hidden", &[0.0, bad], 1, 2)
                .unwrap_err()
                .to_string();
            assert!(
                err.contains("encoder_gru.hidden") && err.contains("column 1"),
                "{err}"
            );
        }
        assert!(HalfMatrix::new("w", &[65504.0, -65504.0], 1, 2).is_ok());
        assert!(HalfMatrix::new("w", &[0.0; 5], 2, 3).is_err());
    }
}
