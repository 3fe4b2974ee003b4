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
#[derive(Clone, Debug, Default)]
pub struct SparseRows<V> {
    pub offsets: Vec<usize>,
    pub cols: Vec<u32>,
    pub vals: Vec<V>,
}

impl<V: Copy + Default + Send + Sync> SparseRows<V> {
    pub fn rows(&self) -> usize {
        self.offsets.len().saturating_sub(1)
    }

    /// Off-diagonal entries stored.
    pub fn nnz(&self) -> usize {
        self.offsets.last().copied().unwrap_or(0)
    }

    /// (columns, values) of row i.
    #[inline(always)]
    pub fn row(&self, i: usize) -> (&[u32], &[V]) {
        let (a, b) = (self.offsets[i], self.offsets[i + 1]);
        (&self.cols[a..b], &self.vals[a..b])
    }

    /// (column, value) pairs of row i.
    #[inline(always)]
    pub fn entries(&self, i: usize) -> impl Iterator<Item = (u32, V)> + '_ {
        let (c, v) = self.row(i);
        c.iter().copied().zip(v.iter().copied())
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
        let (cols, vals) = pairs.data.iter().copied().unzip();
        SparseRows { offsets: pairs.offsets, cols, vals }
    }
}
