//! Compressed-row storage filled in parallel in two passes (count, then fill), reusing its
//! buffers between steps so that a rebuild does not allocate once the capacity is reached.

use rayon::prelude::*;

/// Rows of variable length: row `i` is `data[offsets[i]..offsets[i+1]]`.
#[derive(Clone, Debug, Default)]
pub struct Csr<T> {
    pub offsets: Vec<usize>,
    pub data: Vec<T>,
}

/// A raw pointer that rayon tasks may share; each task writes a disjoint range.
#[derive(Clone, Copy)]
struct SharedMut<T>(*mut T);
unsafe impl<T> Send for SharedMut<T> {}
unsafe impl<T> Sync for SharedMut<T> {}

/// Makes room for `len` entries in `v` with about 10 % headroom, without the slack of the
/// doubling growth: a buffer that must grow gets `len` + 10 %, and one left more than 25 %
/// too large (by an earlier, larger state) is trimmed to that. A buffer whose sizes drift
/// slowly from step to step is then reallocated only when it outgrows its headroom.
pub fn trim_to_headroom<T>(v: &mut Vec<T>, len: usize) {
    let target = len + len / 10 + 64;
    if v.capacity() < len {
        v.reserve_exact(target - v.len());
    } else if v.capacity() > len + len / 4 + 64 {
        v.truncate(len);
        v.shrink_to(target);
    }
}

/// Row offsets from the row lengths `count(i)` (counted in parallel, summed in order);
/// returns the total.
fn fill_offsets(offsets: &mut Vec<usize>, n_rows: usize, count: impl Fn(usize) -> usize + Sync) -> usize {
    offsets.resize(n_rows + 1, 0);
    offsets[0] = 0;
    offsets[1..].par_iter_mut().enumerate().for_each(|(i, o)| *o = count(i));
    for i in 0..n_rows {
        offsets[i + 1] += offsets[i];
    }
    offsets[n_rows]
}

/// Bytes a vector holds on the heap (its capacity, not its length).
pub fn vec_bytes<T>(v: &Vec<T>) -> usize {
    v.capacity() * std::mem::size_of::<T>()
}

impl<T> Csr<T> {
    /// Bytes held on the heap (capacities).
    pub fn heap_bytes(&self) -> usize {
        vec_bytes(&self.offsets) + vec_bytes(&self.data)
    }
}

impl<T: Copy + Default + Send + Sync> Csr<T> {
    pub fn rows(&self) -> usize {
        self.offsets.len().saturating_sub(1)
    }

    #[inline(always)]
    pub fn row(&self, i: usize) -> &[T] {
        &self.data[self.offsets[i]..self.offsets[i + 1]]
    }

    /// Rebuilds the rows: `count(i)` gives the length of row i, and `fill(i, out)` writes
    /// exactly that many entries into `out`.
    pub fn rebuild<C, F>(&mut self, n_rows: usize, count: C, fill: F)
    where
        C: Fn(usize) -> usize + Sync,
        F: Fn(usize, &mut [T]) + Sync,
    {
        let mut none = vec![(); n_rows]; // zero-sized: no allocation
        self.rebuild_with(n_rows, count, |i, out| fill(i, out), &mut none);
    }

    /// As [`Csr::rebuild`], with `fill` also returning a value per row, stored in `row_out[i]`
    /// (so that a row's other results come out of the same pass over its neighbours).
    pub fn rebuild_with<C, F, R>(&mut self, n_rows: usize, count: C, fill: F, row_out: &mut [R])
    where
        C: Fn(usize) -> usize + Sync,
        F: Fn(usize, &mut [T]) -> R + Sync,
        R: Send,
    {
        assert_eq!(row_out.len(), n_rows);
        let total = fill_offsets(&mut self.offsets, n_rows, count);
        trim_to_headroom(&mut self.data, total);
        self.data.resize(total, T::default());
        let ptr = SharedMut(self.data.as_mut_ptr());
        let offsets = &self.offsets;
        row_out.par_iter_mut().enumerate().for_each(|(i, ro)| {
            let p = ptr;
            let (a, b) = (offsets[i], offsets[i + 1]);
            // SAFETY: offsets are non-decreasing and end at data.len(), so the ranges
            // [a, b) of different rows are disjoint and in bounds.
            let out = unsafe { std::slice::from_raw_parts_mut(p.0.add(a), b - a) };
            *ro = fill(i, out);
        });
    }
}

/// Compressed rows stored as a structure of arrays: row `i` has the columns
/// `cols[offsets[i]..offsets[i+1]]` and the values `vals[..]` of the same range. Against rows
/// of (u32, f64) pairs (16 bytes each, 4 of them padding) an f64 entry takes 12 bytes, so a
/// matrix–vector product, bound by memory traffic, moves a quarter less.
///
/// The structure (offsets and columns) is written only by the methods here, which keep
/// `col_bound` above every column: a product then checks the vector's length once per row,
/// not once per entry ([`SparseRows::row_dot`]).
#[derive(Clone, Debug, Default)]
pub struct SparseRows<V> {
    offsets: Vec<usize>,
    cols: Vec<u32>,
    pub vals: Vec<V>,
    /// 1 + the largest column (0 when there is no entry).
    col_bound: usize,
}

/// 1 + the largest of `cols` (0 for none), in parallel for long slices.
fn column_bound(cols: &[u32]) -> usize {
    cols.par_iter().with_min_len(1 << 14).map(|&c| c as usize + 1).max().unwrap_or(0)
}

impl<V: Copy + Default + Send + Sync> SparseRows<V> {
    pub fn rows(&self) -> usize {
        self.offsets.len().saturating_sub(1)
    }

    /// Off-diagonal entries stored.
    pub fn nnz(&self) -> usize {
        self.offsets.last().copied().unwrap_or(0)
    }

    /// Row i's entries are `offsets()[i]..offsets()[i + 1]` of `cols()` and `vals`.
    pub fn offsets(&self) -> &[usize] {
        &self.offsets
    }

    pub fn cols(&self) -> &[u32] {
        &self.cols
    }

    /// 1 + the largest column stored (0 when there is none).
    pub fn col_bound(&self) -> usize {
        self.col_bound
    }

    /// (columns, values) of row i.
    #[inline(always)]
    pub fn row(&self, i: usize) -> (&[u32], &[V]) {
        let (a, b) = (self.offsets[i], self.offsets[i + 1]);
        (&self.cols[a..b], &self.vals[a..b])
    }

    /// Σ_k vals[k] x[cols[k]] over the entries k of row i, with `vals` any values aligned
    /// with this structure's entries (its own, or a rounded copy). Two partial sums, even and
    /// odd entries, added at the end: the loop is bound by the latency of the additions
    /// otherwise. The gathers from x are unchecked: x is checked once, to reach past every
    /// column.
    #[inline(always)]
    pub fn row_dot<W: Copy + Into<f64>>(&self, i: usize, vals: &[W], x: &[f64]) -> f64 {
        assert!(x.len() >= self.col_bound, "vector shorter than the matrix's columns");
        let (a, b) = (self.offsets[i], self.offsets[i + 1]);
        let (cols, vals) = (&self.cols[a..b], &vals[a..b]);
        let (mut s0, mut s1) = (0.0, 0.0);
        let mut k = 0;
        while k + 1 < cols.len() {
            // SAFETY: k + 1 < cols.len() = vals.len(), and every stored column is below
            // col_bound ≤ x.len() (asserted above).
            unsafe {
                let (j0, j1) = (*cols.get_unchecked(k) as usize, *cols.get_unchecked(k + 1) as usize);
                s0 += (*vals.get_unchecked(k)).into() * *x.get_unchecked(j0);
                s1 += (*vals.get_unchecked(k + 1)).into() * *x.get_unchecked(j1);
            }
            k += 2;
        }
        if k < cols.len() {
            s0 += vals[k].into() * x[cols[k] as usize];
        }
        s0 + s1
    }

    /// (column, value) pairs of row i.
    #[inline(always)]
    pub fn entries(&self, i: usize) -> impl Iterator<Item = (u32, V)> + '_ {
        let (c, v) = self.row(i);
        c.iter().copied().zip(v.iter().copied())
    }

    /// Makes this a copy of the first `n` rows of `src` (capacities kept).
    pub fn copy_rows_from(&mut self, src: &SparseRows<V>, n: usize) {
        let nnz = src.offsets[n];
        self.offsets.clear();
        self.offsets.extend_from_slice(&src.offsets[..=n]);
        self.cols.clear();
        self.cols.extend_from_slice(&src.cols[..nnz]);
        self.vals.clear();
        self.vals.extend_from_slice(&src.vals[..nnz]);
        self.col_bound = column_bound(&self.cols);
    }

    /// Bytes held on the heap (capacities).
    pub fn heap_bytes(&self) -> usize {
        vec_bytes(&self.offsets) + vec_bytes(&self.cols) + vec_bytes(&self.vals)
    }

    /// Rebuilds the rows as [`Csr::rebuild_with`]: `count(i)` gives the length of row i and
    /// `fill(i, cols, vals)` writes exactly that many entries, returning a value per row
    /// stored in `row_out[i]`.
    pub fn rebuild_with<C, F, R>(&mut self, n_rows: usize, count: C, fill: F, row_out: &mut [R])
    where
        C: Fn(usize) -> usize + Sync,
        F: Fn(usize, &mut [u32], &mut [V]) -> R + Sync,
        R: Send,
    {
        assert_eq!(row_out.len(), n_rows);
        let total = fill_offsets(&mut self.offsets, n_rows, count);
        trim_to_headroom(&mut self.cols, total);
        trim_to_headroom(&mut self.vals, total);
        self.cols.resize(total, 0);
        self.vals.resize(total, V::default());
        let (pc, pv) = (SharedMut(self.cols.as_mut_ptr()), SharedMut(self.vals.as_mut_ptr()));
        let offsets = &self.offsets;
        row_out.par_iter_mut().enumerate().for_each(|(i, ro)| {
            let (pc, pv) = (pc, pv);
            let (a, b) = (offsets[i], offsets[i + 1]);
            // SAFETY: offsets are non-decreasing and end at the arrays' length, so the ranges
            // [a, b) of different rows are disjoint and in bounds.
            let (c, v) = unsafe {
                (std::slice::from_raw_parts_mut(pc.0.add(a), b - a), std::slice::from_raw_parts_mut(pv.0.add(a), b - a))
            };
            *ro = fill(i, c, v);
        });
        self.col_bound = column_bound(&self.cols);
    }

    /// [`SparseRows::rebuild_with`] without a per-row result.
    pub fn rebuild<C, F>(&mut self, n_rows: usize, count: C, fill: F)
    where
        C: Fn(usize) -> usize + Sync,
        F: Fn(usize, &mut [u32], &mut [V]) + Sync,
    {
        let mut none = vec![(); n_rows];
        self.rebuild_with(n_rows, count, |i, c, v| fill(i, c, v), &mut none);
    }
}

impl<V: Copy> From<Csr<(u32, V)>> for SparseRows<V> {
    /// Rows of (column, value) pairs split into columns and values.
    fn from(pairs: Csr<(u32, V)>) -> Self {
        let (cols, vals): (Vec<u32>, Vec<V>) = pairs.data.iter().copied().unzip();
        let col_bound = column_bound(&cols);
        SparseRows { offsets: pairs.offsets, cols, vals, col_bound }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rows of 0 to 6 entries (odd and even lengths), columns scattered over 0..9.
    fn rows() -> SparseRows<f64> {
        let mut m = SparseRows::<f64>::default();
        m.rebuild(7, |i| i, |i, c, v| {
            for k in 0..i {
                c[k] = ((3 * i + 5 * k) % 9) as u32;
                v[k] = 0.25 + i as f64 - 0.5 * k as f64;
            }
        });
        m
    }

    #[test]
    fn row_dot_is_the_row_times_the_vector_for_every_length_and_value_type() {
        let m = rows();
        assert_eq!(m.col_bound(), 9);
        let x: Vec<f64> = (0..9).map(|j| 1.0 / (j as f64 + 1.5)).collect();
        let v32: Vec<f32> = m.vals.iter().map(|&v| v as f32).collect();
        for i in 0..m.rows() {
            let (cols, vals) = m.row(i);
            let naive: f64 = cols.iter().zip(vals).map(|(&j, &v)| v * x[j as usize]).sum();
            assert!((m.row_dot(i, &m.vals, &x) - naive).abs() <= 1e-14 * naive.abs().max(1.0), "row {i}");
            let naive32: f64 = cols.iter().zip(&v32[m.offsets()[i]..]).map(|(&j, &v)| v as f64 * x[j as usize]).sum();
            assert!((m.row_dot(i, &v32, &x) - naive32).abs() <= 1e-14 * naive32.abs().max(1.0), "row {i} (f32)");
        }
    }

    #[test]
    #[should_panic(expected = "vector shorter than the matrix's columns")]
    fn row_dot_refuses_a_vector_short_of_the_columns() {
        let m = rows();
        let x = vec![1.0; 8]; // column 8 is stored
        m.row_dot(0, &m.vals, &x);
    }

    #[test]
    fn copied_rows_keep_a_column_bound() {
        let m = rows();
        let mut c = SparseRows::<f64>::default();
        c.copy_rows_from(&m, 4);
        assert_eq!(c.rows(), 4);
        assert_eq!(c.nnz(), m.offsets()[4]);
        assert!(c.cols().iter().all(|&j| (j as usize) < c.col_bound()));
    }
}
