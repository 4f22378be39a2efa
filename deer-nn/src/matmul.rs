//! [`matmul`]: `C = A·B` (or `C += A·B`) on plain `f32` slices, through the `gemm` crate
//! (the same AVX-512 kernels burn's `flex` backend calls), with no allocation.
//!
//! One of the three places deer allows `unsafe` code (with `half_matrix.rs`' AVX2 kernel and
//! deer-envs' MuJoCo log hook): `gemm` takes raw pointers and strides.
//! [`MatRef`] and [`matmul`] check every shape and stride against the slices' lengths
//! before the call, so the safe API cannot reach outside a slice.
#![allow(unsafe_code)]

use gemm::Parallelism;
use pulp::{Simd, WithSimd};

/// A read-only `rows × cols` matrix in a slice, row-major or (after [`MatRef::t`])
/// transposed, without copying.
#[derive(Clone, Copy, Debug)]
pub struct MatRef<'a> {
    data: &'a [f32],
    rows: usize,
    cols: usize,
    row_stride: usize,
    col_stride: usize,
}

impl<'a> MatRef<'a> {
    /// The row-major `rows × cols` matrix in the first `rows · cols` values of `data`.
    ///
    /// # Panics
    /// If `data` holds fewer than `rows · cols` values.
    pub fn new(data: &'a [f32], rows: usize, cols: usize) -> Self {
        assert!(
            data.len() >= rows * cols,
            "matmul: a {rows}×{cols} matrix in {} values",
            data.len()
        );
        Self {
            data,
            rows,
            cols,
            row_stride: cols,
            col_stride: 1,
        }
    }

    /// The transpose (a view: nothing is copied).
    pub fn t(self) -> Self {
        Self {
            rows: self.cols,
            cols: self.rows,
            row_stride: self.col_stride,
            col_stride: self.row_stride,
            ..self
        }
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Number of columns.
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// Whether every element the strides address lies inside the slice.
    fn in_bounds(&self) -> bool {
        self.rows == 0
            || self.cols == 0
            || (self.rows - 1) * self.row_stride + (self.cols - 1) * self.col_stride
                < self.data.len()
    }
}

/// `dst = lhs · rhs`, or `dst += lhs · rhs` when `accumulate`; `dst` is row-major
/// `lhs.rows() × rhs.cols()`. Single-threaded: callers run independent products as
/// parallel tasks, which uses two cores better than splitting one 256-wide product.
///
/// # Panics
/// If the inner dimensions differ or `dst` is too short.
pub fn matmul(dst: &mut [f32], lhs: MatRef<'_>, rhs: MatRef<'_>, accumulate: bool) {
    let (m, k, n) = (lhs.rows, lhs.cols, rhs.cols);
    assert_eq!(k, rhs.rows, "matmul: [{m}×{k}]·[{}×{n}]", rhs.rows);
    assert!(
        dst.len() >= m * n,
        "matmul: a {m}×{n} result in {} values",
        dst.len()
    );
    assert!(
        lhs.in_bounds() && rhs.in_bounds(),
        "matmul: a view outside its slice"
    );
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        if !accumulate {
            dst[..m * n].fill(0.0);
        }
        return;
    }
    if m == 1 && lhs.col_stride == 1 && rhs.col_stride == 1 {
        row_times_matrix(&mut dst[..n], &lhs.data[..k], rhs, accumulate);
        return;
    }
    let stride = |s: usize| isize::try_from(s).unwrap_or(isize::MAX);
    // SAFETY: `dst` holds `m·n` values written row-major (column stride 1, row stride n);
    // every element `lhs` and `rhs` address lies inside their slices (`in_bounds`); `dst`
    // is borrowed mutably, so it aliases neither input.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            1,
            stride(n),
            accumulate,
            lhs.data.as_ptr(),
            stride(lhs.col_stride),
            stride(lhs.row_stride),
            rhs.data.as_ptr(),
            stride(rhs.col_stride),
            stride(rhs.row_stride),
            1.0f32,
            1.0f32,
            false,
            false,
            false,
            Parallelism::None,
        );
    }
}

/// `dst (+)= x · B` for one row `x` and a `B` whose rows are contiguous: `B`'s rows
/// scaled and summed four at a time, so `dst` stays in cache while `B` streams through
/// once. `gemm` packs `B` on every call, which for one row costs more than the product
/// (the online encoder's GRU steps, an agent acting). Vectorised explicitly for the
/// processor's widest vectors through `pulp` (AVX-512 or AVX2 with FMA where present):
/// past the first level of cache it runs at the second level's bandwidth (measured here:
/// ~75 GB/s, a 256×768 product in ~11 µs).
fn row_times_matrix(dst: &mut [f32], x: &[f32], b: MatRef<'_>, accumulate: bool) {
    if !accumulate {
        dst.fill(0.0);
    }
    pulp::Arch::new().dispatch(RowTimesMatrix { dst, x, b });
}

/// The kernel of [`row_times_matrix`].
struct RowTimesMatrix<'a, 'b> {
    dst: &'a mut [f32],
    x: &'a [f32],
    b: MatRef<'b>,
}

impl WithSimd for RowTimesMatrix<'_, '_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: Simd>(self, simd: S) {
        let Self { dst, x, b } = self;
        let n = dst.len();
        let row = |p: usize| &b.data[p * b.row_stride..p * b.row_stride + n];
        let (head, tail) = S::as_mut_simd_f32s(dst);
        let mut p = 0;
        while p + 4 <= x.len() {
            let rows = [row(p), row(p + 1), row(p + 2), row(p + 3)];
            let [r0, r1, r2, r3] = rows.map(|r| S::as_simd_f32s(r));
            let [x0, x1, x2, x3] = [x[p], x[p + 1], x[p + 2], x[p + 3]];
            let [s0, s1, s2, s3] = [x0, x1, x2, x3].map(|v| simd.splat_f32s(v));
            for ((((d, a), b), c), e) in head.iter_mut().zip(r0.0).zip(r1.0).zip(r2.0).zip(r3.0) {
                let acc = simd.mul_add_e_f32s(s0, *a, *d);
                let acc = simd.mul_add_e_f32s(s1, *b, acc);
                let acc = simd.mul_add_e_f32s(s2, *c, acc);
                *d = simd.mul_add_e_f32s(s3, *e, acc);
            }
            for ((((d, a), b), c), e) in tail.iter_mut().zip(r0.1).zip(r1.1).zip(r2.1).zip(r3.1) {
                *d += x0 * a + x1 * b + x2 * c + x3 * e;
            }
            p += 4;
        }
        for (q, &xq) in x.iter().enumerate().skip(p) {
            let (rh, rt) = S::as_simd_f32s(row(q));
            let sq = simd.splat_f32s(xq);
            for (d, v) in head.iter_mut().zip(rh) {
                *d = simd.mul_add_e_f32s(sq, *v, *d);
            }
            for (d, v) in tail.iter_mut().zip(rt) {
                *d += xq * v;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn naive(a: &[f32], b: &[f32], m: usize, k: usize, n: usize) -> Vec<f32> {
        (0..m * n)
            .map(|idx| {
                let (i, j) = (idx / n, idx % n);
                (0..k).map(|p| a[i * k + p] * b[p * n + j]).sum()
            })
            .collect()
    }

    #[test]
    fn products_and_transposed_views_match_the_textbook_sum() {
        let (m, k, n) = (5, 7, 3);
        let a: Vec<f32> = (0..m * k).map(|i| (i as f32 * 0.37).sin()).collect();
        let b: Vec<f32> = (0..k * n).map(|i| (i as f32 * 0.11).cos()).collect();
        let expected = naive(&a, &b, m, k, n);
        let mut c = vec![0.0; m * n];
        matmul(&mut c, MatRef::new(&a, m, k), MatRef::new(&b, k, n), false);
        for (x, y) in c.iter().zip(&expected) {
            assert!((x - y).abs() < 1e-5);
        }
        // (Bᵀ)ᵀ from a transposed copy, and accumulation doubling the result.
        let bt: Vec<f32> = (0..n * k).map(|i| b[(i % k) * n + i / k]).collect();
        matmul(
            &mut c,
            MatRef::new(&a, m, k),
            MatRef::new(&bt, n, k).t(),
            true,
        );
        for (x, y) in c.iter().zip(&expected) {
            assert!((x - 2.0 * y).abs() < 1e-5);
        }
    }

    #[test]
    fn one_row_products_match_the_textbook_sum() {
        // The single-row path, with a remainder after its four-row blocks, and a strided
        // right-hand side (every row of a wider matrix's first columns).
        for (k, n) in [(7, 5), (8, 3), (1, 4), (9, 37), (12, 64)] {
            let a: Vec<f32> = (0..k).map(|i| (i as f32 * 0.37).sin()).collect();
            let b: Vec<f32> = (0..k * (n + 2)).map(|i| (i as f32 * 0.11).cos()).collect();
            let narrow: Vec<f32> = (0..k * n).map(|i| b[(i / n) * (n + 2) + i % n]).collect();
            let expected = naive(&a, &narrow, 1, k, n);
            let view = MatRef {
                data: &b,
                rows: k,
                cols: n,
                row_stride: n + 2,
                col_stride: 1,
            };
            let mut c = vec![1.0; n];
            matmul(&mut c, MatRef::new(&a, 1, k), view, false);
            for (x, y) in c.iter().zip(&expected) {
                assert!((x - y).abs() < 1e-5, "{k}×{n}: {x} vs {y}");
            }
            matmul(&mut c, MatRef::new(&a, 1, k), view, true);
            for (x, y) in c.iter().zip(&expected) {
                assert!((x - 2.0 * y).abs() < 1e-5, "{k}×{n}: {x} vs {y}");
            }
        }
    }

    #[test]
    #[should_panic(expected = "matmul")]
    fn mismatched_inner_dimensions_panic() {
        let a = vec![0.0; 6];
        let mut c = vec![0.0; 4];
        matmul(&mut c, MatRef::new(&a, 2, 3), MatRef::new(&a, 2, 3), false);
    }
}
