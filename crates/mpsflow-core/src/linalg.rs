//! Parallel vector kernels with reductions in a fixed order.
//!
//! Sums are taken over fixed chunks of `CHUNK` entries in parallel, then the chunk sums are added
//! serially in chunk order, so a result does not depend on the number of threads or on how
//! rayon happened to split the work: runs are bit-for-bit reproducible.

use rayon::prelude::*;

pub const CHUNK: usize = 2048;

/// Vectors shorter than this are swept on one thread: below it a fork–join costs more than
/// the arithmetic. The step runs on a worker of the pool (`Engine::advance`), where a fork is
/// a push onto the worker's own deque; measured on the 2D dam break at 13.6k particles, this
/// threshold at 4,096 against 16,384 made the solve 10.4 → 9.1 ms per step (1,024: no
/// further gain). The chunked summation order is the same either way, so results do not
/// change.
pub const SERIAL_BELOW: usize = 4_096;

/// Minimum rayon piece length for a sweep over `n` items: unsplittable (one thread) below
/// `serial_below`, else `piece`.
#[inline]
pub fn piece_len(n: usize, serial_below: usize, piece: usize) -> usize {
    if n < serial_below {
        usize::MAX
    } else {
        piece
    }
}

/// Deterministic parallel dot product. `partials` is scratch space reused between calls.
pub fn dot(a: &[f64], b: &[f64], partials: &mut Vec<f64>) -> f64 {
    a.par_chunks(CHUNK)
        .zip(b.par_chunks(CHUNK))
        .with_min_len(piece_len(a.len(), SERIAL_BELOW, 1))
        .map(|(x, y)| x.iter().zip(y).map(|(p, q)| p * q).sum::<f64>())
        .collect_into_vec(partials);
    partials.iter().sum()
}

/// Σ_{i<n} f(i), summed per fixed chunk of [`CHUNK`] entries and then over the chunks in
/// order, as [`dot`] sums (`sum_in_chunks(n, p, |i| a[i] * b[i])` gives the bits of
/// `dot(a, b, p)`). One thread below [`SERIAL_BELOW`] entries. `partials` is scratch.
pub fn sum_in_chunks<F: Fn(usize) -> f64 + Sync>(n: usize, partials: &mut Vec<f64>, f: F) -> f64 {
    (0..n.div_ceil(CHUNK))
        .into_par_iter()
        .with_min_len(piece_len(n, SERIAL_BELOW, 1))
        .map(|c| (c * CHUNK..((c + 1) * CHUNK).min(n)).map(&f).sum::<f64>())
        .collect_into_vec(partials);
    partials.iter().sum()
}

/// Sets `out[i] = f(i)` for every i and returns Σ_i weight[i] out[i], in one pass: the sum is
/// taken per fixed chunk of [`CHUNK`] entries, then over the chunks in order, exactly as
/// [`dot`] sums (so `fill_and_dot(out, w, ..)` gives the bits of filling `out`, then
/// `dot(w, out)`). One thread below `serial_below` entries. `partials` is scratch.
pub fn fill_and_dot<F: Fn(usize) -> f64 + Sync>(
    out: &mut [f64],
    weight: &[f64],
    serial_below: usize,
    partials: &mut Vec<f64>,
    f: F,
) -> f64 {
    let n = out.len();
    out.par_chunks_mut(CHUNK)
        .enumerate()
        .with_min_len(piece_len(n, serial_below, 1))
        .map(|(c, chunk)| {
            let mut d = 0.0;
            for (k, o) in chunk.iter_mut().enumerate() {
                let i = c * CHUNK + k;
                *o = f(i);
                d += weight[i] * *o;
            }
            d
        })
        .collect_into_vec(partials);
    partials.iter().sum()
}

/// Deterministic parallel maximum of `f(i)` over 0..n (max is exact, so any order is fine).
pub fn max_of<F: Fn(usize) -> f64 + Sync + Send>(n: usize, f: F) -> f64 {
    (0..n).into_par_iter().map(f).reduce(|| 0.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The general chunked sum takes dot's order exactly, on 1 and 2 threads and below the
    /// serial threshold.
    #[test]
    fn sum_in_chunks_gives_the_bits_of_dot() {
        for n in [100usize, 10_000] {
            let a: Vec<f64> = (0..n).map(|i| ((i * 7919) % 1000) as f64 * 1e-3 - 0.5).collect();
            let b: Vec<f64> = (0..n).map(|i| ((i * 104729) % 997) as f64 * 1e-2).collect();
            let mut partials = Vec::new();
            for threads in [1, 2] {
                let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
                let d = pool.install(|| dot(&a, &b, &mut partials));
                let s = pool.install(|| sum_in_chunks(n, &mut partials, |i| a[i] * b[i]));
                assert_eq!(d.to_bits(), s.to_bits(), "n={n}, {threads} threads");
            }
        }
    }

    #[test]
    fn dot_matches_serial_and_is_thread_count_independent() {
        let a: Vec<f64> = (0..10_000).map(|i| ((i * 7919) % 1000) as f64 * 1e-3 - 0.5).collect();
        let b: Vec<f64> = (0..10_000).map(|i| ((i * 104729) % 997) as f64 * 1e-2).collect();
        let serial: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
        let mut partials = Vec::new();
        let d2 = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        let d1 = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        let r2 = d2.install(|| dot(&a, &b, &mut partials));
        let r1 = d1.install(|| dot(&a, &b, &mut partials));
        assert_eq!(r1.to_bits(), r2.to_bits());
        assert!((r1 - serial).abs() <= 1e-9 * serial.abs());
    }
}
