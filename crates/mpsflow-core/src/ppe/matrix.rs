//! Sparse PPE matrix: the diagonal apart, off-diagonal entries in compressed rows.

use crate::csr::SparseRows;
use crate::linalg::{fill_and_dot, SERIAL_BELOW};
use rayon::prelude::*;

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

    /// y = A x
    pub fn mul(&self, x: &[f64], y: &mut [f64]) {
        y.par_iter_mut().enumerate().with_min_len(256).for_each(|(i, yi)| {
            let mut s = self.diag[i] * x[i];
            let (cols, vals) = self.off.row(i);
            for (&j, &a) in cols.iter().zip(vals) {
                s += a * x[j as usize];
            }
            *yi = s;
        });
    }

    /// y = A x, returning x·y: one pass for the product and the dot product of CG, the dot
    /// summed as [`crate::linalg::dot`] sums it (the same bits whatever the thread count).
    pub fn mul_dot(&self, x: &[f64], y: &mut [f64], partials: &mut Vec<f64>) -> f64 {
        fill_and_dot(y, x, SERIAL_BELOW, partials, |i| {
            let mut s = self.diag[i] * x[i];
            let (cols, vals) = self.off.row(i);
            for (&j, &a) in cols.iter().zip(vals) {
                s += a * x[j as usize];
            }
            s
        })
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
    pub fn regularise_floating_groups(
        &mut self,
        shift: f64,
        seen: &mut Vec<bool>,
        queue: &mut Vec<u32>,
    ) -> usize {
        let n = self.rows();
        seen.clear();
        seen.resize(n, false);
        // the seeds in parallel (a pass over every entry), the search itself serially
        seen.par_iter_mut().enumerate().with_min_len(1024).for_each(|(i, s)| *s = self.strictly_dominant(i));
        queue.clear();
        queue.extend((0..n as u32).filter(|&i| seen[i as usize]));
        let mut head = 0;
        while head < queue.len() {
            let i = queue[head] as usize;
            head += 1;
            for &j in self.off.row(i).0 {
                let j = j as usize;
                if !seen[j] {
                    seen[j] = true;
                    queue.push(j as u32);
                }
            }
        }
        let mut shifted = 0;
        for i in 0..n {
            if !seen[i] {
                self.diag[i] *= 1.0 + shift;
                shifted += 1;
            }
        }
        shifted
    }
}
