//! Row-wise helpers of the flat seq2seq: concatenating and splitting the columns of
//! row-major matrices, and a bias gradient's column sums.

/// `out[i] += Σ_rows m[row, i]` (a bias gradient).
pub(super) fn add_column_sums(out: &mut [f32], m: &[f32]) {
    let width = out.len();
    for row in m.chunks_exact(width) {
        for (o, v) in out.iter_mut().zip(row) {
            *o += v;
        }
    }
}

/// Writes the rows `[left_i, right_i]` into `dst`.
pub(super) fn concat_rows(
    dst: &mut [f32],
    left: &[f32],
    left_cols: usize,
    right: &[f32],
    right_cols: usize,
) {
    let width = left_cols + right_cols;
    for (row, (l, r)) in dst.chunks_exact_mut(width).zip(
        left.chunks_exact(left_cols)
            .zip(right.chunks_exact(right_cols)),
    ) {
        row[..left_cols].copy_from_slice(l);
        row[left_cols..].copy_from_slice(r);
    }
}

/// Splits the rows of `src` (`[rows, left + right]`): the left part is written into
/// `left`, the right part added into `right`.
pub(super) fn split_rows(
    src: &[f32],
    left: &mut [f32],
    left_cols: usize,
    right: &mut [f32],
    right_cols: usize,
) {
    let width = left_cols + right_cols;
    for (row, (l, r)) in src.chunks_exact(width).zip(
        left.chunks_exact_mut(left_cols)
            .zip(right.chunks_exact_mut(right_cols)),
    ) {
        l.copy_from_slice(&row[..left_cols]);
        for (x, y) in r.iter_mut().zip(&row[left_cols..]) {
            *x += y;
        }
    }
}
