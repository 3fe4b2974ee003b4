//! Sparse PPE matrix: the diagonal apart, off-diagonal entries in compressed rows.

use crate::csr::SparseRows;
use crate::linalg::{fill_and_dot, SERIAL_BELOW};
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

/// Rows a task of the floating-group search claims before it appends them to the queue.
const BATCH: usize = 256;
/// A frontier shorter than this is searched on one thread.
const FRONTIER_SERIAL_BELOW: usize = 2048;
/// Rows of the frontier per task.
const FRONTIER_PIECE: usize = 512;

/// The search queue written by several tasks at positions each reserved for itself.
#[derive(Clone, Copy)]
struct SharedQueue(*mut u32);
unsafe impl Send for SharedQueue {}
unsafe impl Sync for SharedQueue {}

impl SharedQueue {
    /// Writes `rows` at a position reserved by advancing `tail`.
    fn append(&self, tail: &AtomicUsize, rows: &[u32]) {
        if rows.is_empty() {
            return;
        }
        let at = tail.fetch_add(rows.len(), Ordering::Relaxed);
        // SAFETY: each row is claimed once, so the tail never passes the queue's length (the
        // number of rows), and the range [at, at + len) is this call's alone.
        unsafe { std::ptr::copy_nonoverlapping(rows.as_ptr(), self.0.add(at), rows.len()) };
    }
}

#[derive(Clone, Debug, Default)]
pub struct PpeMatrix {
    pub diag: Vec<f64>,
    /// Columns and values of the off-diagonal entries of each row.
    pub off: SparseRows<f64>,
}

impl PpeMatrix {
    pub fn rows(&self) -> usize {
        self.diag.len()
    }

    /// The MPS Laplacian −⟨∇²⟩ (weights w = re/r − 1, without the factor 2d/(λ n0)) of an
    /// n × n × n lattice of unit spacing: Neumann on the four sides and the bottom (a
    /// neighbour outside is left out of row and diagonal), Dirichlet p = 0 just above the top
    /// (its weight stays on the diagonal). The 3D reference system of the AMG tests, benches
    /// and `examples/amg_lattice.rs`.
    pub fn lattice_laplacian_3d(n: usize, re: f64) -> PpeMatrix {
        let reach = re.floor() as i64;
        let m = n as i64;
        let idx = |i: i64, j: i64, k: i64| ((k * m + j) * m + i) as usize;
        let inside = |c: i64| (0..m).contains(&c);
        let nn = n * n * n;
        let mut rows = vec![Vec::new(); nn];
        let mut diag = vec![0.0; nn];
        for k in 0..m {
            for j in 0..m {
                for i in 0..m {
                    let me = idx(i, j, k);
                    for dk in -reach..=reach {
                        for dj in -reach..=reach {
                            for di in -reach..=reach {
                                let w = crate::kernel::weight(((di * di + dj * dj + dk * dk) as f64).sqrt(), re);
                                let (a, b, c) = (i + di, j + dj, k + dk);
                                if w <= 0.0 || !(inside(a) && inside(b) && c >= 0) {
                                    continue;
                                }
                                diag[me] += w;
                                if c < m {
                                    rows[me].push((idx(a, b, c) as u32, -w));
                                }
                            }
                        }
                    }
                }
            }
        }
        let mut off = crate::csr::Csr::default();
        off.rebuild(nn, |r| rows[r].len(), |r, o| o.copy_from_slice(&rows[r]));
        PpeMatrix { diag, off: off.into() }
    }

    /// y = A x
    pub fn mul(&self, x: &[f64], y: &mut [f64]) {
        y.par_iter_mut().enumerate().with_min_len(256).for_each(|(i, yi)| {
            *yi = self.row_dot(i, x);
        });
    }

    /// y = A x, returning x·y: one pass for the product and the dot product of CG, the dot
    /// summed as [`crate::linalg::dot`] sums it (the same bits whatever the thread count).
    pub fn mul_dot(&self, x: &[f64], y: &mut [f64], partials: &mut Vec<f64>) -> f64 {
        fill_and_dot(y, x, SERIAL_BELOW, partials, |i| self.row_dot(i, x))
    }

    /// (A x)_i = a_ii x_i + Σ_j a_ij x_j.
    #[inline(always)]
    pub fn row_dot(&self, i: usize, x: &[f64]) -> f64 {
        self.diag[i] * x[i] + self.off.row_dot(i, &self.off.vals, x)
    }

    /// True where row i has more weight on the diagonal than off it (a Dirichlet neighbour).
    pub fn strictly_dominant(&self, i: usize) -> bool {
        let off: f64 = self.off.row(i).1.iter().map(|a| a.abs()).sum();
        self.diag[i] - off > 1e-12 * self.diag[i]
    }

    /// Groups of unknowns connected to no Dirichlet particle make A singular (pure Neumann).
    /// Finds them by a breadth-first search from every strictly dominant row and adds
    /// `shift × diag` to the diagonal of each unreached row: a weak tie to p = 0, like a small
    /// compressibility. Returns the number of rows shifted. `seen` and `queue` are scratch.
    ///
    /// The search is level-synchronous and parallel without locks: each level's frontier is
    /// split between tasks, a row is claimed by an atomic swap of its flag (so each is queued
    /// once), and a task appends what it claimed in batches at a position reserved by one
    /// atomic add. The order within a level then depends on the threads; the set of reached
    /// rows, the only result, does not.
    pub fn regularise_floating_groups(
        &mut self,
        shift: f64,
        seen: &mut Vec<bool>,
        queue: &mut Vec<u32>,
    ) -> usize {
        let n = self.rows();
        seen.clear();
        seen.resize(n, false);
        seen.par_iter_mut().enumerate().with_min_len(1024).for_each(|(i, s)| *s = self.strictly_dominant(i));
        queue.clear();
        queue.extend((0..n as u32).filter(|&i| seen[i as usize]));
        let seeds = queue.len();
        queue.resize(n, 0);
        // SAFETY: AtomicBool has the size, alignment and bit validity of bool, and `seen` is
        // not otherwise used while `claimed` lives.
        let claimed: &[AtomicBool] = unsafe { &*(seen.as_mut_slice() as *mut [bool] as *const [AtomicBool]) };
        let off = &self.off;
        let (mut lo, mut hi) = (0, seeds);
        while lo < hi {
            let tail = AtomicUsize::new(hi);
            let base = queue.as_mut_ptr();
            let out = SharedQueue(base);
            // SAFETY: the frontier [lo, hi) is only read while the tasks write at hi and beyond
            let frontier = unsafe { std::slice::from_raw_parts(base.add(lo), hi - lo) };
            let visit = |rows: &[u32]| {
                let mut batch = [0u32; BATCH];
                let mut len = 0;
                for &i in rows {
                    for &j in off.row(i as usize).0 {
                        let flag = &claimed[j as usize];
                        if !flag.load(Ordering::Relaxed) && !flag.swap(true, Ordering::Relaxed) {
                            batch[len] = j;
                            len += 1;
                            if len == BATCH {
                                out.append(&tail, &batch);
                                len = 0;
                            }
                        }
                    }
                }
                out.append(&tail, &batch[..len]);
            };
            if frontier.len() < FRONTIER_SERIAL_BELOW {
                visit(frontier);
            } else {
                frontier.par_chunks(FRONTIER_PIECE).for_each(visit);
            }
            (lo, hi) = (hi, tail.into_inner());
        }
        queue.truncate(hi);
        let (diag, seen) = (&mut self.diag, &*seen);
        diag.par_iter_mut()
            .zip(seen.par_iter())
            .with_min_len(4096)
            .map(|(d, &reached)| {
                if reached {
                    0
                } else {
                    *d *= 1.0 + shift;
                    1
                }
            })
            .sum()
    }
}
