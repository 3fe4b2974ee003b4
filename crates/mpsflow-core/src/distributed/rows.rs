//! The PPE's rows with global numbers across ranks: rank r holds a contiguous block of global
//! rows, after those of ranks 0..r (hypre's IJ layout), and each column names the global row
//! of the unknown it couples to.

use crate::ppe::PpeMatrix;
use mpi::collective::SystemOperation;
use mpi::topology::SimpleCommunicator;
use mpi::traits::*;
use std::os::raw::c_int;

/// This rank's first global row and the global number of rows, from each rank's row count:
/// the exclusive prefix sum and the sum over the ranks.
pub fn first_row(world: &SimpleCommunicator, local_rows: usize) -> (usize, usize) {
    let n = local_rows as u64;
    let mut first = 0u64;
    world.exclusive_scan_into(&n, &mut first, SystemOperation::sum());
    if world.rank() == 0 {
        // MPI leaves rank 0's exclusive scan undefined
        first = 0;
    }
    let mut total = 0u64;
    world.all_reduce_into(&n, &mut total, SystemOperation::sum());
    (first as usize, total as usize)
}

/// A rank's block of rows in the layout hypre's IJ interface takes: diagonal first in each
/// row, global 32-bit column numbers (Debian's hypre is built with 32-bit HYPRE_BigInt, so a
/// system is limited to 2³¹ − 1 rows).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct GlobalRows {
    /// Global number of this rank's first row.
    pub first: usize,
    pub row_len: Vec<c_int>,
    pub cols: Vec<c_int>,
    pub vals: Vec<f64>,
}

impl GlobalRows {
    pub fn len(&self) -> usize {
        self.row_len.len()
    }

    pub fn is_empty(&self) -> bool {
        self.row_len.is_empty()
    }

    /// Rows `rows` of `a` in that order, as global rows `first`, `first + 1`, ...; column j of
    /// `a` becomes global column `global[j]` (the global row of a's row j, wherever it is
    /// held).
    pub fn from_matrix(a: &PpeMatrix, rows: &[usize], global: &[u32], first: usize) -> Self {
        let mut g = GlobalRows { first, ..Default::default() };
        for &i in rows {
            let (cols, vals) = a.off.row(i);
            g.row_len.push(cols.len() as c_int + 1);
            g.cols.push(global[i] as c_int);
            g.vals.push(a.diag[i]);
            g.cols.extend(cols.iter().map(|&j| global[j as usize] as c_int));
            g.vals.extend_from_slice(vals);
        }
        g
    }
}
