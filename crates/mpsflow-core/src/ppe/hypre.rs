//! Conjugate gradients preconditioned by hypre's BoomerAMG (Henson & Yang 2002, Appl. Numer.
//! Math. 41, 155–177), through hypre's IJ interface — the library-backed alternative to the
//! Rust AMG of [`super::amg`], built only with the `hypre` feature (it links libHYPRE and MPI;
//! docs/numerics.md, *PPE solvers*).
//!
//! The settings are the usual ones for Poisson problems on unstructured points: HMIS
//! coarsening, extended+i interpolation with at most 4 entries per row, one sweep of
//! symmetric hybrid Gauss–Seidel before and after (symmetric, so that the V-cycle is an SPD
//! preconditioner for CG), strength threshold 0.25 in 2D and 0.5 in 3D. hypre builds its own
//! copy of the matrix and its own hierarchy in every call: the PPE's matrix changes every
//! step, and hypre keeps no hierarchy it could re-index. Debian's libhypre is built without
//! OpenMP, so on one process the solve runs on one thread whatever the thread count.

use super::matrix::PpeMatrix;
use super::solver::SolveStats;
use crate::error::SolverFailure;
use std::os::raw::{c_double, c_int};
use std::sync::Mutex;

extern "C" {
    fn mpsflow_hypre_pcg_boomeramg(
        n: c_int,
        row_len: *const c_int,
        row_ids: *const c_int,
        cols: *const c_int,
        vals: *const c_double,
        b: *const c_double,
        x: *mut c_double,
        tol: c_double,
        max_iterations: c_int,
        strong_threshold: c_double,
        iterations: *mut c_int,
        relative_residual: *mut c_double,
        setup_seconds: *mut c_double,
    ) -> c_int;
}

#[cfg(feature = "mpi")]
extern "C" {
    fn mpsflow_hypre_pcg_boomeramg_across(
        comm: mpi::ffi::MPI_Comm,
        first: c_int,
        n: c_int,
        row_len: *const c_int,
        row_ids: *const c_int,
        cols: *const c_int,
        vals: *const c_double,
        b: *const c_double,
        x: *mut c_double,
        tol: c_double,
        max_iterations: c_int,
        strong_threshold: c_double,
        iterations: *mut c_int,
        relative_residual: *mut c_double,
        setup_seconds: *mut c_double,
    ) -> c_int;
}

/// hypre and MPI are called from one thread at a time (MPI_THREAD_SERIALIZED), whichever
/// engine asks.
static HYPRE_LOCK: Mutex<()> = Mutex::new(());

/// The PPE matrix in the layout hypre's IJ interface takes (diagonal first in each row, 32-bit
/// indices), in buffers kept between solves.
#[derive(Clone, Debug, Default)]
pub struct HyprePcg {
    row_len: Vec<c_int>,
    row_ids: Vec<c_int>,
    cols: Vec<c_int>,
    vals: Vec<f64>,
    /// BoomerAMG's strength threshold θ.
    pub strong_threshold: f64,
    /// Seconds of setup (the copy into hypre and its hierarchy) since the last
    /// [`HyprePcg::take_setup_seconds`].
    setup_seconds: f64,
}

impl HyprePcg {
    /// θ = 0.25 in 2D, 0.5 in 3D: hypre's advice for 3D Laplacians, where 0.25 gives
    /// operator complexities that grow with the problem.
    pub fn for_dimension(dim: usize) -> Self {
        HyprePcg { strong_threshold: if dim >= 3 { 0.5 } else { 0.25 }, ..Default::default() }
    }

    /// The setup seconds accumulated since the last call, and a reset.
    pub fn take_setup_seconds(&mut self) -> f64 {
        std::mem::take(&mut self.setup_seconds)
    }

    /// Heap bytes of the buffers on this side (hypre's own copies not counted).
    pub fn heap_bytes(&self) -> usize {
        use crate::csr::vec_bytes;
        vec_bytes(&self.row_len) + vec_bytes(&self.row_ids) + vec_bytes(&self.cols) + vec_bytes(&self.vals)
    }

    /// Solves A x = b to ‖b − A x‖ ≤ tol ‖b‖, `x` holding the initial guess. An error names
    /// the failure of hypre or MPI; not reaching the tolerance is reported in the stats.
    pub fn solve(&mut self, a: &PpeMatrix, b: &[f64], x: &mut [f64], tol: f64, max_iterations: usize) -> Result<SolveStats, SolverFailure> {
        let n = a.rows();
        if n == 0 {
            return Ok(SolveStats { iterations: 0, relative_residual: 0.0, converged: true });
        }
        if n > c_int::MAX as usize || a.off.nnz() + n > c_int::MAX as usize {
            return Err(SolverFailure::TooManyUnknowns { unknowns: n });
        }
        self.row_len.clear();
        self.row_ids.clear();
        self.cols.clear();
        self.vals.clear();
        for i in 0..n {
            let (cols, vals) = a.off.row(i);
            self.row_len.push(cols.len() as c_int + 1);
            self.row_ids.push(i as c_int);
            self.cols.push(i as c_int);
            self.vals.push(a.diag[i]);
            self.cols.extend(cols.iter().map(|&j| j as c_int));
            self.vals.extend_from_slice(vals);
        }
        let mut iterations: c_int = 0;
        let mut relative_residual: c_double = f64::NAN;
        let mut setup_seconds: c_double = 0.0;
        let rc = {
            let _guard = HYPRE_LOCK.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
            // SAFETY: every pointer is to a live buffer of the length the C side reads: n rows
            // of row_len[i] entries in cols and vals, n values in b and x.
            unsafe {
                mpsflow_hypre_pcg_boomeramg(
                    n as c_int,
                    self.row_len.as_ptr(),
                    self.row_ids.as_ptr(),
                    self.cols.as_ptr(),
                    self.vals.as_ptr(),
                    b.as_ptr(),
                    x.as_mut_ptr(),
                    tol,
                    max_iterations.min(c_int::MAX as usize) as c_int,
                    self.strong_threshold,
                    &mut iterations,
                    &mut relative_residual,
                    &mut setup_seconds,
                )
            }
        };
        self.setup_seconds += setup_seconds;
        if rc < 0 {
            return Err(SolverFailure::LibraryStart);
        }
        let converged = relative_residual.is_finite() && relative_residual <= tol;
        if rc != 0 && !converged {
            // hypre flags a solve that stopped at its cap; any other error is reported as such
            if (iterations as usize) < max_iterations {
                return Err(SolverFailure::ErrorFlag { code: rc as i32, iterations: iterations as usize });
            }
        }
        Ok(SolveStats { iterations: iterations as usize, relative_residual, converged })
    }
}

/// Solves the system whose rows are spread over the ranks of `world` (each rank its block
/// `rows`, its values of b and of x, the initial guess) by BoomerAMG-PCG with the settings of
/// [`HyprePcg`] (θ = `strong_threshold`), to ‖b − A x‖ ≤ tol ‖b‖ in the global two-norm.
/// Every rank of `world` calls it (a rank with no rows too) and gets the same statistics.
#[cfg(feature = "mpi")]
pub fn solve_across(
    world: &mpi::topology::SimpleCommunicator,
    rows: &crate::distributed::rows::GlobalRows,
    b: &[f64],
    x: &mut [f64],
    tol: f64,
    max_iterations: usize,
    strong_threshold: f64,
) -> Result<SolveStats, SolverFailure> {
    use mpi::raw::AsRaw;
    let n = rows.len();
    assert!(b.len() == n && x.len() == n, "b and x hold this rank's rows");
    if rows.first + n > c_int::MAX as usize || rows.cols.len() > c_int::MAX as usize {
        return Err(SolverFailure::TooManyUnknowns { unknowns: rows.first + n });
    }
    let row_ids: Vec<c_int> = (rows.first..rows.first + n).map(|r| r as c_int).collect();
    let mut iterations: c_int = 0;
    let mut relative_residual: c_double = f64::NAN;
    let mut setup_seconds: c_double = 0.0;
    let rc = {
        let _guard = HYPRE_LOCK.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
        // SAFETY: every pointer is to a live buffer of the length the C side reads: n rows of
        // row_len[i] entries in cols and vals, n values in row_ids, b and x; the communicator
        // is a live one of the MPI the crate was built against.
        unsafe {
            mpsflow_hypre_pcg_boomeramg_across(
                world.as_raw(),
                rows.first as c_int,
                n as c_int,
                rows.row_len.as_ptr(),
                row_ids.as_ptr(),
                rows.cols.as_ptr(),
                rows.vals.as_ptr(),
                b.as_ptr(),
                x.as_mut_ptr(),
                tol,
                max_iterations.min(c_int::MAX as usize) as c_int,
                strong_threshold,
                &mut iterations,
                &mut relative_residual,
                &mut setup_seconds,
            )
        }
    };
    if rc < 0 {
        return Err(SolverFailure::LibraryStart);
    }
    let converged = relative_residual.is_finite() && relative_residual <= tol;
    if rc != 0 && !converged && (iterations as usize) < max_iterations {
        return Err(SolverFailure::ErrorFlag { code: rc as i32, iterations: iterations as usize });
    }
    Ok(SolveStats { iterations: iterations as usize, relative_residual, converged })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ppe::amg::tests::{rhs, true_residual as relative_residual};
    use crate::ppe::amg::{AmgParams, AmgPcg};
    use crate::ppe::solver::tests::random_ppe;

    /// The same system solved by BoomerAMG-PCG and by the Rust AMG-PCG, both to 1e-10: the
    /// same pressure to 1e-7 of its largest value (the check that every solver gives
    /// the same pressure), and hypre's residual checked here, not taken from its report.
    #[test]
    fn boomeramg_gives_the_pressure_of_the_rust_amg() {
        let a = random_ppe(120, 120, 5);
        let n = a.rows();
        let b = rhs(&a);
        let tol = 1e-10;
        let mut x_hypre = vec![0.0; n];
        let stats = HyprePcg::for_dimension(2).solve(&a, &b, &mut x_hypre, tol, 500).unwrap();
        assert!(stats.converged, "{stats:?}");
        assert!(relative_residual(&a, &b, &x_hypre) <= 2.0 * tol, "{stats:?}");
        let mut x_rust = vec![0.0; n];
        let rust = AmgPcg::new(AmgParams::for_dimension(2)).solve(&a, &b, &mut x_rust, tol, 500);
        assert!(rust.converged, "{rust:?}");
        let scale = x_rust.iter().fold(0.0f64, |s, v| s.max(v.abs()));
        let worst = x_hypre.iter().zip(&x_rust).fold(0.0f64, |s, (h, r)| s.max((h - r).abs()));
        assert!(worst <= 1e-7 * scale, "largest difference {worst:e} against |p|max {scale:e}");
    }

    /// The initial guess is used (warm start): from the solution itself no iteration is
    /// needed beyond the first check.
    #[test]
    fn warm_start_from_the_solution_needs_at_most_one_iteration() {
        let a = random_ppe(40, 40, 2);
        let b = rhs(&a);
        let mut x = vec![0.0; a.rows()];
        let mut solver = HyprePcg::for_dimension(2);
        let first = solver.solve(&a, &b, &mut x, 1e-9, 500).unwrap();
        assert!(first.converged && first.iterations > 3, "{first:?}");
        let again = solver.solve(&a, &b, &mut x, 1e-9, 500).unwrap();
        assert!(again.converged && again.iterations <= 1, "{again:?}");
    }

    /// BoomerAMG-PCG iterations to 1e-8 on PPE-pattern matrices from 1,024 to 99,856 unknowns
    /// stay within 1.5× (the multigrid target), beside the Rust AMG's (run with
    /// --nocapture to read the table).
    #[test]
    fn boomeramg_iterations_stay_flat_with_size() {
        println!("{:>7} {:>12} {:>9}", "n", "hypre iters", "rust iters");
        let mut iterations = Vec::new();
        for side in [32usize, 100, 316] {
            let a = random_ppe(side, side, 3);
            let b = rhs(&a);
            let mut x = vec![0.0; a.rows()];
            let h = HyprePcg::for_dimension(2).solve(&a, &b, &mut x, 1e-8, 500).unwrap();
            assert!(h.converged, "n = {}: {h:?}", a.rows());
            assert!(relative_residual(&a, &b, &x) <= 2e-8);
            let mut y = vec![0.0; a.rows()];
            let r = AmgPcg::new(AmgParams::for_dimension(2)).solve(&a, &b, &mut y, 1e-8, 500);
            println!("{:>7} {:>12} {:>9}", a.rows(), h.iterations, r.iterations);
            iterations.push(h.iterations as f64);
        }
        let (first, last) = (iterations[0], *iterations.last().unwrap());
        assert!(last <= 1.5 * first, "iterations grow {first} -> {last}");
    }

    /// A system of zero rows is solved without calling hypre.
    #[test]
    fn empty_system_is_trivially_solved() {
        let a = PpeMatrix::default();
        let stats = HyprePcg::for_dimension(3).solve(&a, &[], &mut [], 1e-8, 10).unwrap();
        assert!(stats.converged && stats.iterations == 0);
    }
}
