//! Preconditioned conjugate gradients, warm-started from the given initial guess, with the
//! Jacobi and block symmetric Gauss–Seidel preconditioners here and the AMG one in
//! [`super::amg`].

use super::matrix::PpeMatrix;
use crate::csr::SparseRows;
use crate::linalg::{dot, piece_len, CHUNK, SERIAL_BELOW};
use rayon::prelude::*;

#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SolveStats {
    pub iterations: usize,
    /// ‖b − A x‖ / ‖b‖ at exit (recurrence residual).
    pub relative_residual: f64,
    pub converged: bool,
}

/// A preconditioner M ≈ A⁻¹ for conjugate gradients: `apply` sets z = M r. It must be
/// symmetric positive definite for CG to converge.
pub trait Preconditioner {
    fn apply(&mut self, a: &PpeMatrix, r: &[f64], z: &mut [f64]);

    /// z = M r, returning r·z (CG needs both; a preconditioner may fuse the dot product into
    /// its last pass). The dot must be summed as [`dot`] sums it.
    fn apply_dot(&mut self, a: &PpeMatrix, r: &[f64], z: &mut [f64], partials: &mut Vec<f64>) -> f64 {
        self.apply(a, r, z);
        dot(r, z, partials)
    }
}

/// The diagonal (Jacobi) preconditioner, z_i = r_i / A_ii.
#[derive(Clone, Copy, Debug, Default)]
pub struct Jacobi;

impl Preconditioner for Jacobi {
    fn apply(&mut self, a: &PpeMatrix, r: &[f64], z: &mut [f64]) {
        z.par_iter_mut().zip(r.par_iter()).zip(a.diag.par_iter()).for_each(|((z, r), m)| *z = r / m);
    }
}

/// Block symmetric Gauss–Seidel, the parallel form of SGS: the rows are cut into fixed blocks
/// of [`CHUNK`] consecutive rows (cell-sorted particles, so a block is a compact patch of the
/// domain), and within each block z solves M_b z = r with M_b = (D + L_b) D⁻¹ (D + U_b), where
/// L_b and U_b are the block's couplings below and above the diagonal: one forward sweep
/// (D + L_b) y = r, one backward sweep (D + U_b) z = D y. Couplings between blocks are left
/// out (block Jacobi across blocks), so the blocks are independent and run in parallel.
/// A is symmetric, so U_b = L_bᵀ and M = diag(M_b) is symmetric positive definite (a valid
/// CG preconditioner); the blocks do not depend on the thread count, so neither do the
/// results.
///
/// [`BlockSgs::prepare`] splits each row once per solve into its L_b and U_b entries (columns
/// relative to the block's first row), so that each sweep reads only its own half of the
/// block's entries, without a test per entry.
#[derive(Clone, Debug, Default)]
pub struct BlockSgs {
    lower: SparseRows<f64>,
    upper: SparseRows<f64>,
}

impl BlockSgs {
    /// Heap bytes of the split rows.
    pub fn heap_bytes(&self) -> usize {
        self.lower.heap_bytes() + self.upper.heap_bytes()
    }

    /// Splits the in-block couplings of `a` into L_b and U_b (kept between solves; no
    /// allocation once the buffers have grown).
    pub fn prepare(&mut self, a: &PpeMatrix) {
        let n = a.rows();
        // whether the coupling i–j is in row i's block and below (or above) the diagonal
        let in_part = |i: usize, j: usize, below: bool| {
            let lo = i / CHUNK * CHUNK;
            if below { j >= lo && j < i } else { j > i && j < (lo + CHUNK).min(n) }
        };
        let count = |i: usize, below: bool| a.off.row(i).0.iter().filter(|&&j| in_part(i, j as usize, below)).count();
        let fill = |i: usize, cols: &mut [u32], vals: &mut [f64], below: bool| {
            let lo = (i / CHUNK * CHUNK) as u32;
            let mut k = 0;
            for (j, v) in a.off.entries(i) {
                if in_part(i, j as usize, below) {
                    cols[k] = j - lo;
                    vals[k] = v;
                    k += 1;
                }
            }
        };
        self.lower.rebuild(n, |i| count(i, true), |i, c, v| fill(i, c, v, true));
        self.upper.rebuild(n, |i| count(i, false), |i, c, v| fill(i, c, v, false));
    }

    /// Both sweeps on block `k` (rows from `k × CHUNK`), returning Σ r_i z_i over the block.
    fn block(&self, diag: &[f64], k: usize, r: &[f64], z: &mut [f64]) -> f64 {
        let lo = k * CHUNK;
        for (local, i) in (lo..lo + z.len()).enumerate() {
            let (cols, vals) = self.lower.row(i);
            let mut s = r[local];
            for (&j, &v) in cols.iter().zip(vals) {
                s -= v * z[j as usize];
            }
            z[local] = s / diag[i];
        }
        for (local, i) in (lo..lo + z.len()).enumerate().rev() {
            let (cols, vals) = self.upper.row(i);
            let mut s = 0.0;
            for (&j, &v) in cols.iter().zip(vals) {
                s += v * z[j as usize];
            }
            z[local] -= s / diag[i];
        }
        r.iter().zip(z.iter()).map(|(p, q)| p * q).sum()
    }
}

impl Preconditioner for BlockSgs {
    /// Needs [`BlockSgs::prepare`] on `a` first.
    fn apply(&mut self, a: &PpeMatrix, r: &[f64], z: &mut [f64]) {
        let mut partials = Vec::new();
        self.apply_dot(a, r, z, &mut partials);
    }

    /// The dot is summed per block of [`CHUNK`] rows in block order, as [`dot`] sums it.
    fn apply_dot(&mut self, a: &PpeMatrix, r: &[f64], z: &mut [f64], partials: &mut Vec<f64>) -> f64 {
        debug_assert_eq!(self.lower.rows(), a.rows(), "BlockSgs::prepare not called on this matrix");
        let this = &*self;
        z.par_chunks_mut(CHUNK)
            .zip(r.par_chunks(CHUNK))
            .enumerate()
            .with_min_len(piece_len(r.len(), SERIAL_BELOW, 1))
            .map(|(k, (zc, rc))| this.block(&a.diag, k, rc, zc))
            .collect_into_vec(partials);
        partials.iter().sum()
    }
}

/// Preconditioned conjugate gradients; the workspace is kept between solves so that a solve
/// does not allocate.
#[derive(Clone, Debug, Default)]
pub struct Cg {
    r: Vec<f64>,
    z: Vec<f64>,
    d: Vec<f64>,
    q: Vec<f64>,
    partials: Vec<f64>,
}

impl Cg {
    /// Heap bytes of the work vectors.
    pub fn heap_bytes(&self) -> usize {
        use crate::csr::vec_bytes;
        vec_bytes(&self.r) + vec_bytes(&self.z) + vec_bytes(&self.d) + vec_bytes(&self.q) + vec_bytes(&self.partials)
    }

    /// Solves A x = b to ‖b − A x‖ ≤ tol ‖b‖ (recurrence residual) with preconditioner `m`;
    /// `x` holds the initial guess on entry (warm start).
    pub fn solve<M: Preconditioner>(
        &mut self,
        a: &PpeMatrix,
        b: &[f64],
        x: &mut [f64],
        tol: f64,
        max_iterations: usize,
        m: &mut M,
    ) -> SolveStats {
        let n = a.rows();
        for v in [&mut self.r, &mut self.z, &mut self.d, &mut self.q] {
            v.resize(n, 0.0);
        }
        let b_norm = dot(b, b, &mut self.partials).sqrt();
        if n == 0 || b_norm == 0.0 {
            x.iter_mut().for_each(|v| *v = 0.0);
            return SolveStats { iterations: 0, relative_residual: 0.0, converged: true };
        }
        // r = b − A x
        a.mul(x, &mut self.q);
        self.r.par_iter_mut().zip(b.par_iter()).zip(self.q.par_iter()).for_each(|((r, b), q)| {
            *r = b - q
        });
        let mut r_norm = dot(&self.r, &self.r, &mut self.partials).sqrt();
        if r_norm <= tol * b_norm {
            return SolveStats { iterations: 0, relative_residual: r_norm / b_norm, converged: true };
        }
        let mut rz = m.apply_dot(a, &self.r, &mut self.z, &mut self.partials);
        self.d.copy_from_slice(&self.z);
        for it in 1..=max_iterations {
            let dq = a.mul_dot(&self.d, &mut self.q, &mut self.partials);
            let alpha = rz / dq;
            // x += α d; r −= α q; ‖r‖² in fixed chunk order
            x.par_chunks_mut(CHUNK)
                .zip(self.r.par_chunks_mut(CHUNK))
                .zip(self.d.par_chunks(CHUNK).zip(self.q.par_chunks(CHUNK)))
                .with_min_len(piece_len(n, SERIAL_BELOW, 1))
                .map(|((xc, rc), (dc, qc))| {
                    let mut s = 0.0;
                    for k in 0..xc.len() {
                        xc[k] += alpha * dc[k];
                        rc[k] -= alpha * qc[k];
                        s += rc[k] * rc[k];
                    }
                    s
                })
                .collect_into_vec(&mut self.partials);
            r_norm = self.partials.iter().sum::<f64>().sqrt();
            if r_norm <= tol * b_norm || !r_norm.is_finite() {
                return SolveStats {
                    iterations: it,
                    relative_residual: r_norm / b_norm,
                    converged: r_norm.is_finite(),
                };
            }
            let rz_new = m.apply_dot(a, &self.r, &mut self.z, &mut self.partials);
            let beta = rz_new / rz;
            rz = rz_new;
            self.d.par_iter_mut().zip(self.z.par_iter()).with_min_len(piece_len(n, SERIAL_BELOW, 1024)).for_each(|(d, z)| *d = z + beta * *d);
        }
        SolveStats { iterations: max_iterations, relative_residual: r_norm / b_norm, converged: false }
    }
}

/// Conjugate gradients preconditioned by Jacobi or by block symmetric Gauss–Seidel.
#[derive(Clone, Debug, Default)]
pub struct Pcg {
    cg: Cg,
    sgs: BlockSgs,
}

impl Pcg {
    pub fn heap_bytes(&self) -> usize {
        self.cg.heap_bytes() + self.sgs.heap_bytes()
    }

    /// Solves A x = b to ‖b − A x‖ ≤ tol ‖b‖; `x` holds the initial guess on entry.
    pub fn solve(
        &mut self,
        a: &PpeMatrix,
        b: &[f64],
        x: &mut [f64],
        tol: f64,
        max_iterations: usize,
    ) -> SolveStats {
        self.cg.solve(a, b, x, tol, max_iterations, &mut Jacobi)
    }

    /// The same with the block symmetric Gauss–Seidel preconditioner ([`BlockSgs`]).
    pub fn solve_sgs(
        &mut self,
        a: &PpeMatrix,
        b: &[f64],
        x: &mut [f64],
        tol: f64,
        max_iterations: usize,
    ) -> SolveStats {
        self.sgs.prepare(a);
        self.cg.solve(a, b, x, tol, max_iterations, &mut self.sgs)
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::csr::Csr;

    /// A random SPD system with the PPE's pattern: a 2D lattice graph of MPS weights with a
    /// Dirichlet row band, diag = Σ weights (+ Dirichlet weights).
    pub(crate) fn random_ppe(nx: usize, ny: usize, seed: u64) -> PpeMatrix {
        let mut s = seed;
        let mut rnd = move || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let n = nx * ny;
        let idx = |i: usize, j: usize| j * nx + i;
        // symmetric random weights on the lattice neighbours within 2 cells
        let mut entries: Vec<Vec<(u32, f64)>> = vec![Vec::new(); n];
        for j in 0..ny {
            for i in 0..nx {
                for dj in 0..=2i64 {
                    for di in -2..=2i64 {
                        if dj == 0 && di <= 0 {
                            continue;
                        }
                        let (ii, jj) = (i as i64 + di, j as i64 + dj);
                        if ii < 0 || ii >= nx as i64 || jj >= ny as i64 {
                            continue;
                        }
                        let r = ((di * di + dj * dj) as f64).sqrt();
                        if r >= 2.1 {
                            continue;
                        }
                        let w = (2.1 / r - 1.0) * (0.5 + rnd());
                        let (a, b) = (idx(i, j), idx(ii as usize, jj as usize));
                        entries[a].push((b as u32, -w));
                        entries[b].push((a as u32, -w));
                    }
                }
            }
        }
        let mut diag: Vec<f64> = entries.iter().map(|row| -row.iter().map(|e| e.1).sum::<f64>()).collect();
        for i in 0..nx {
            diag[idx(i, ny - 1)] += 1.0 + rnd(); // top row touches the free surface
        }
        let mut off = Csr::default();
        off.rebuild(n, |i| entries[i].len(), |i, out| out.copy_from_slice(&entries[i]));
        PpeMatrix { diag, off: off.into() }
    }

    #[test]
    fn pcg_reaches_tolerance_on_random_spd_ppe_pattern() {
        let a = random_ppe(30, 40, 3);
        let n = a.rows();
        let x_true: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin()).collect();
        let mut b = vec![0.0; n];
        a.mul(&x_true, &mut b);
        let mut x = vec![0.0; n];
        let stats = Pcg::default().solve(&a, &b, &mut x, 1e-8, 5000);
        assert!(stats.converged, "{stats:?}");
        // true residual, not only the recurrence
        let mut ax = vec![0.0; n];
        a.mul(&x, &mut ax);
        let res: f64 = ax.iter().zip(&b).map(|(p, q)| (p - q) * (p - q)).sum::<f64>().sqrt();
        let bn: f64 = b.iter().map(|v| v * v).sum::<f64>().sqrt();
        assert!(res <= 1.5e-8 * bn, "true residual {}", res / bn);
        // symmetric, positive diagonal, weakly dominant
        for i in 0..n {
            assert!(a.diag[i] > 0.0);
            let off: f64 = a.off.row(i).1.iter().map(|v| v.abs()).sum();
            assert!(a.diag[i] >= off * (1.0 - 1e-12));
            for (j, v) in a.off.entries(i) {
                let back = a.off.entries(j as usize).find(|e| e.0 as usize == i).unwrap();
                assert_eq!(back.1, v);
            }
        }
    }

    #[test]
    fn warm_start_from_solution_takes_no_iteration() {
        let a = random_ppe(10, 10, 5);
        let x_true: Vec<f64> = (0..a.rows()).map(|i| i as f64).collect();
        let mut b = vec![0.0; a.rows()];
        a.mul(&x_true, &mut b);
        let mut x = x_true.clone();
        let stats = Pcg::default().solve(&a, &b, &mut x, 1e-8, 100);
        assert_eq!(stats.iterations, 0);
    }

    /// Block SGS is a symmetric preconditioner (u·M⁻¹v = v·M⁻¹u to round-off), gives the same
    /// bits on 1 and 2 threads, and takes fewer CG iterations than Jacobi to the same
    /// tolerance on PPE-pattern matrices (measured: see the printed table, --nocapture).
    #[test]
    fn block_sgs_is_symmetric_thread_independent_and_beats_jacobi() {
        let a = random_ppe(150, 100, 7); // 15,000 rows: 8 blocks, a partial last one
        let n = a.rows();
        let u: Vec<f64> = (0..n).map(|i| ((i * 37) % 101) as f64 / 101.0 - 0.5).collect();
        let v: Vec<f64> = (0..n).map(|i| ((i as f64) * 0.71).sin()).collect();
        let (mut mu, mut mv) = (vec![0.0; n], vec![0.0; n]);
        let mut scratch = Vec::new();
        let mut sgs = BlockSgs::default();
        sgs.prepare(&a);
        sgs.apply(&a, &u, &mut mu);
        sgs.apply(&a, &v, &mut mv);
        let (umv, vmu) = (dot(&u, &mv, &mut scratch), dot(&v, &mu, &mut scratch));
        assert!((umv - vmu).abs() <= 1e-12 * umv.abs().max(vmu.abs()), "{umv} against {vmu}");
        assert!(dot(&u, &mu, &mut scratch) > 0.0 && dot(&v, &mv, &mut scratch) > 0.0);

        let x_true: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin() + 0.5).collect();
        let mut b = vec![0.0; n];
        a.mul(&x_true, &mut b);
        let solve = |threads: usize, sgs: bool| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            let mut x = vec![0.0; n];
            let mut pcg = Pcg::default();
            let st = pool.install(|| if sgs { pcg.solve_sgs(&a, &b, &mut x, 1e-8, 5000) } else { pcg.solve(&a, &b, &mut x, 1e-8, 5000) });
            (st, x)
        };
        let (s1, x1) = solve(1, true);
        let (s2, x2) = solve(2, true);
        let (j, _) = solve(2, false);
        println!("n = {n}: block SGS {} iterations, Jacobi {}", s1.iterations, j.iterations);
        assert!(s1.converged && j.converged);
        assert_eq!(s1.iterations, s2.iterations);
        assert!(x1.iter().zip(&x2).all(|(p, q)| p.to_bits() == q.to_bits()));
        let err = x1.iter().zip(&x_true).fold(0.0f64, |m, (p, q)| m.max((p - q).abs()));
        assert!(err < 1e-5, "max error {err}");
        assert!((s1.iterations as f64) < 0.75 * j.iterations as f64, "{s1:?} against {j:?}");
    }

    #[test]
    fn floating_group_is_regularised() {
        // two disconnected 1D chains; only the first touches a Dirichlet neighbour
        let rows: Vec<Vec<(u32, f64)>> =
            vec![vec![(1, -1.0)], vec![(0, -1.0)], vec![(3, -1.0)], vec![(2, -1.0)]];
        let mut off = Csr::default();
        off.rebuild(4, |i| rows[i].len(), |i, o| o.copy_from_slice(&rows[i]));
        let mut a = PpeMatrix { diag: vec![2.0, 1.0, 1.0, 1.0], off: off.into() };
        let (mut seen, mut queue) = (Vec::new(), Vec::new());
        assert_eq!(a.regularise_floating_groups(0.01, &mut seen, &mut queue), 2);
        assert_eq!(a.diag, vec![2.0, 1.0, 1.01, 1.01]);
    }

    /// The parallel search (frontiers of thousands of rows) on a large lattice PPE with a
    /// sealed pocket: exactly the pocket's rows are shifted, on 1 and on 2 threads, and again
    /// when the scratch is reused.
    #[test]
    fn floating_group_search_is_exact_in_parallel() {
        // wide, so that the frontiers (from the top row down) have thousands of rows
        let (nx, ny) = (6000usize, 30usize);
        let base = random_ppe(nx, ny, 11);
        // the columns x >= 3000 cut off the rest: a sealed pocket; the only Dirichlet weights
        // on the top row of the other part
        let pocket = |k: usize| k % nx >= 3000;
        let mut rows: Vec<Vec<(u32, f64)>> = Vec::new();
        let mut diag = Vec::new();
        for k in 0..base.rows() {
            let kept: Vec<(u32, f64)> =
                base.off.entries(k).filter(|&(j, _)| pocket(j as usize) == pocket(k)).collect();
            let dirichlet = !pocket(k) && k / nx == ny - 1;
            diag.push(kept.iter().map(|(_, v)| v.abs()).sum::<f64>() + if dirichlet { 1.0 } else { 0.0 });
            rows.push(kept);
        }
        let mut off = Csr::default();
        off.rebuild(rows.len(), |i| rows[i].len(), |i, o| o.copy_from_slice(&rows[i]));
        let a = PpeMatrix { diag, off: off.into() };
        let expected = (0..a.rows()).filter(|&k| pocket(k)).count();
        for threads in [1, 2] {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            let (mut seen, mut queue) = (Vec::new(), Vec::new());
            for _ in 0..2 {
                let mut b = a.clone();
                let shifted = pool.install(|| b.regularise_floating_groups(0.01, &mut seen, &mut queue));
                assert_eq!(shifted, expected, "{threads} thread(s)");
                for k in 0..a.rows() {
                    let factor = if pocket(k) { 1.01 } else { 1.0 };
                    assert_eq!(b.diag[k], a.diag[k] * factor, "row {k}, {threads} thread(s)");
                }
            }
        }
    }
}
