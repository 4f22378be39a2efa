//! NumPy's summation order, so that sums of observations and actions match it to the bit.

use std::ops::Add;

/// NumPy's block size for pairwise summation (`PW_BLOCKSIZE`).
const BLOCK: usize = 128;

/// `np.sum(a)` for a contiguous 1-D array, in NumPy's order: pairwise summation with an
/// eight-way unrolled inner block (numpy `pairwise_sum`, `loops_utils.h.src`), in `T`'s
/// own precision (`f32` for a float32 array, as NumPy 2 keeps it).
///
/// Under 8 elements it is a plain left-to-right sum; a different order changes the last bit
/// of float32 sums in about half of the cases (measured against NumPy 2.4.6).
pub fn numpy_sum<T: Copy + Default + Add<Output = T>>(a: &[T]) -> T {
    let n = a.len();
    if n < 8 {
        a.iter().fold(T::default(), |acc, &x| acc + x)
    } else if n <= BLOCK {
        let mut r = [a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7]];
        let whole = n - n % 8;
        for chunk in a[8..whole].chunks_exact(8) {
            for (acc, &x) in r.iter_mut().zip(chunk) {
                *acc = *acc + x;
            }
        }
        let mut res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        for &x in &a[whole..] {
            res = res + x;
        }
        res
    } else {
        let half = n / 2;
        let half = half - half % 8;
        numpy_sum(&a[..half]) + numpy_sum(&a[half..])
    }
}

/// `np.sum(np.square(a))`: `np.square` is an exact `x * x` elementwise.
pub fn numpy_sum_of_squares<T: Copy + Default + Add<Output = T> + std::ops::Mul<Output = T>>(
    a: &[T],
) -> T {
    let squares: Vec<T> = a.iter().map(|&x| x * x).collect();
    numpy_sum(&squares)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn small_sums_go_left_to_right() {
        assert_eq!(numpy_sum(&[1.0f32, 2.0, 3.0]), 6.0);
        assert_eq!(numpy_sum::<f64>(&[]), 0.0);
    }

    #[test]
    fn eight_and_more_use_the_unrolled_block() {
        // 1e8 + 1 + ... loses the ones left to right in f32, but the block sums them apart.
        let mut a = vec![1.0f32; 16];
        a[0] = 1e8;
        let left_to_right = a.iter().fold(0.0f32, |acc, &x| acc + x);
        assert_eq!(left_to_right, 1e8);
        assert_eq!(numpy_sum(&a), 1e8 + 8.0);
    }

    #[test]
    fn long_arrays_split_in_halves() {
        let a: Vec<f64> = (0..300).map(f64::from).collect();
        assert_eq!(numpy_sum(&a), 299.0 * 300.0 / 2.0);
    }
}
