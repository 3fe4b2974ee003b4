//! Smoothed-aggregation algebraic multigrid (SA-AMG) preconditioner for the PPE, and a
//! conjugate-gradient solver preconditioned by one symmetric V-cycle per iteration.
//!
//! Reference: P. Vaněk, J. Mandel, M. Brezina, *Algebraic multigrid by smoothed aggregation
//! for second and fourth order elliptic problems*, Computing 56 (1996) 179–196.
//!
//! # Setup (per level, from the matrix A of that level)
//! 1. **Strength of connection**: j is strongly connected to i when
//!    |a_ij| ≥ θ √(a_ii a_jj) (θ = [`AmgParams::strength`], 0.08 by default).
//! 2. **Greedy aggregation** (serial, in row order, which is spatial for the PPE):
//!    pass 1 makes an aggregate of every node whose strong neighbourhood is still entirely
//!    free (node + strong neighbours); pass 2 attaches each remaining node to the pass-1
//!    aggregate of its strongest aggregated neighbour; pass 3 groups what is left with its
//!    free strong neighbours. Nodes without any strong connection stay out of the coarse space
//!    (the smoother alone handles them: their rows are strongly dominant).
//! 3. **Tentative prolongator** P0: piecewise constant, P0[i, agg(i)] = 1.
//! 4. **Smoothed prolongator** P = (I − ω D⁻¹ A_F) P0, where A_F is A with the weak
//!    connections dropped and lumped onto the diagonal (so that constants are still
//!    reproduced), D = diag(A).
//! 5. **Galerkin coarse matrix** A_c = Pᵀ (A P) by two parallel sparse products.
//! 6. Recursion until ≤ [`AmgParams::coarse_size`] unknowns (or until the coarsening
//!    stagnates); the coarsest level is solved by a dense Cholesky factorisation (or, should it
//!    still be large, by a fixed number of damped Jacobi sweeps: also a symmetric positive
//!    definite operator).
//!
//! The damping ω of a level (smoother and prolongator smoothing alike) is 4/(3 ρ̂), the choice
//! of Vaněk et al., with ρ̂ an estimate of ρ(D⁻¹A): the largest Ritz value of 12 Lanczos steps
//! times 1.05, capped by the Gershgorin bound. (It was 4/(3 G) with the Gershgorin bound G
//! alone, about 2/3 on the fine level. G ≈ 2.1 there while ρ ≈ 1.31 on the 2D dam break: the
//! smoother was damped 1.5× too much and the prolongator smoothed too little. The estimate took
//! the dam break's PPE iterations per step from 11.7 to 8.2 at 13.6k particles and from 14.6 to
//! 9.3 at 48.5k, and the 3D case's at ~60k fluid from 16.5 to 10.7; BENCHMARKS.md.) The Ritz
//! value is a lower bound of ρ, so ω ρ ≈ 4/3 × 0.95…1 < 2 on every level (tested with ρ taken
//! to convergence): the Jacobi smoother converges in the energy norm.
//!
//! # Cycle
//! A symmetric V(ν, ν) cycle (ν = [`AmgParams::sweeps`], 1 by default) with damped Jacobi
//! pre- and post-smoothing. Since Jacobi is a symmetric smoother, convergent in the energy
//! norm (ω ρ(D⁻¹A) < 2), and the coarsest solve is SPD, the cycle defines a symmetric positive
//! definite preconditioner, valid inside CG.
//!
//! # Precision
//! The setup works in f64. The cycle reads each level's off-diagonal values from a copy
//! rounded to f32 (4 bytes per entry), beside the columns, offsets and f64 diagonal of the
//! level's own f64 matrix (`CycleMatrix`, a view: the columns are shared, not copied; they
//! were copied until 2026-12-14, 8 bytes per entry), with f64 vectors and arithmetic. The
//! cycle is memory bound, so the f32 values cut a third of its matrix traffic (8 bytes per
//! entry read against 12), and sharing the columns keeps one copy of them in the caches for
//! CG's product and the cycle alike. The rounded matrix is still symmetric (a_ij and a_ji are
//! the same f64 rounded the same way) and, its rows being rounded by at most 2⁻²⁴ relative,
//! still satisfies the smoother bound ω ρ(D⁻¹A) < 2 with the margin of 4/3 above: the cycle
//! stays a fixed symmetric positive definite operator, only a marginally different one. The
//! accuracy of the solution is not affected: CG computes its residuals with the f64 matrix.
//!
//! All the SpMV-like kernels are parallel (rayon) on levels of at least [`PAR_ROWS`] rows and
//! serial below, where the fork–join would cost more than the work; every sum is taken in a
//! fixed order, so the results do not depend on the number of threads. Every buffer lives in
//! the structs and is reused from one setup (time step) to the next.

use super::matrix::PpeMatrix;
use super::solver::{Cg, Preconditioner, SolveStats};
use crate::csr::{Csr, SparseRows};
use crate::linalg::{max_of, piece_len};
use rayon::prelude::*;
use std::sync::Mutex;

const UNAGG: u32 = u32::MAX;
const PASS2: u32 = 1 << 31;
/// Levels with fewer rows run their cycle kernels on one thread (1,024 against 4,096 took the
/// 2D dam break's solve at 13.6k particles from 9.1 to 8.5 ms per step, its second level of
/// 1,763 rows then sweeping on both threads; 512 gained nothing).
pub const PAR_ROWS: usize = 1024;

/// Minimum rayon piece length for a sweep over a level of `n` rows: the whole level on one
/// thread below [`PAR_ROWS`].
#[inline]
fn min_len(n: usize) -> usize {
    piece_len(n, PAR_ROWS, 256)
}

/// A level's matrix as the V-cycle reads it: the diagonal and the structure (row offsets and
/// columns) of the level's own f64 matrix, beside its off-diagonal values rounded to f32
/// (held by the hierarchy, 4 bytes per entry: the structure is shared, not copied).
#[derive(Clone, Copy, Debug)]
struct CycleMatrix<'a> {
    diag: &'a [f64],
    off: &'a SparseRows<f64>,
    vals: &'a [f32],
}

/// `out` = the off-diagonal values of `a` rounded to f32, aligned with `a.off`'s entries (no
/// allocation once the buffer has grown to size).
fn round_values(a: &PpeMatrix, out: &mut Vec<f32>) {
    let nnz = a.off.nnz();
    out.resize(nnz, 0.0);
    out.par_iter_mut().zip(a.off.vals[..nnz].par_iter()).with_min_len(4096).for_each(|(d, &v)| *d = v as f32);
}

impl<'a> CycleMatrix<'a> {
    /// `a` with the values `vals` of [`round_values`]`(a)`.
    fn new(a: &'a PpeMatrix, vals: &'a [f32]) -> Self {
        assert_eq!(vals.len(), a.off.nnz(), "the f32 values are of another matrix");
        CycleMatrix { diag: &a.diag, off: &a.off, vals }
    }

    fn rows(&self) -> usize {
        self.diag.len()
    }

    /// Σ_j a_ij x_j, the diagonal included.
    #[inline(always)]
    fn row_dot(&self, i: usize, x: &[f64]) -> f64 {
        self.diag[i] * x[i] + self.off.row_dot(i, self.vals, x)
    }

}

/// Parameters of the hierarchy and of the cycle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AmgParams {
    /// θ of the strength test |a_ij| ≥ θ √(a_ii a_jj).
    pub strength: f64,
    /// Jacobi damping relative to 2/ρ(D⁻¹A): a level's ω (smoother and prolongator smoothing)
    /// is `omega` × 2/ρ̂, ρ̂ the level's estimate of ρ (see module doc); 2/3 gives 4/(3ρ̂).
    pub omega: f64,
    /// Stop coarsening at this many unknowns.
    pub coarse_size: usize,
    /// Largest coarsest level factorised densely; beyond, Jacobi sweeps are used.
    pub max_dense: usize,
    /// Jacobi sweeps on a (too large) coarsest level that is not factorised.
    pub coarse_sweeps: usize,
    /// Maximum number of levels, the fine one included.
    pub max_levels: usize,
    /// Pre- and post-smoothing sweeps ν of the V(ν, ν) cycle.
    pub sweeps: usize,
}

impl AmgParams {
    /// The defaults with the strength threshold for an MPS Laplacian of dimension `d` at the
    /// default radii. θ has to sit below the nearest neighbours' coupling |a_ij|/√(a_ii a_jj),
    /// which falls with the number of neighbours: about 2.1/19 = 0.11 in 2D (re = 3.1 l0) but
    /// only 1.1/14.4 = 0.076 in 3D (re = 2.1 l0), where θ = 0.08 left the interior without a
    /// single strong connection, hence without a coarse space (measured on a 50³ lattice with
    /// a Dirichlet top: 117 AMG-PCG iterations to 1e-8, Jacobi-PCG 155). With θ = 0.03 the
    /// first shells are strong: 17 iterations, operator complexity 1.09
    /// (`examples/amg_lattice.rs`).
    pub fn for_dimension(d: usize) -> Self {
        let strength = if d >= 3 { 0.03 } else { 0.08 };
        AmgParams { strength, ..Default::default() }
    }
}

impl Default for AmgParams {
    fn default() -> Self {
        AmgParams {
            strength: 0.08,
            omega: 2.0 / 3.0,
            coarse_size: 300,
            max_dense: 1200,
            coarse_sweeps: 40,
            max_levels: 20,
            sweeps: 1,
        }
    }
}

/// A raw pointer that rayon tasks may share; each task writes a disjoint range.
struct SendPtr<T>(*mut T);
impl<T> Clone for SendPtr<T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T> Copy for SendPtr<T> {}
unsafe impl<T> Send for SendPtr<T> {}
unsafe impl<T> Sync for SendPtr<T> {}

/// Calls `f(i, &mut data[offsets[i]..offsets[i+1]])` for every row i, in parallel.
fn par_row_slices<T: Send, F: Fn(usize, &mut [T]) + Sync>(offsets: &[usize], data: &mut [T], f: F) {
    let n = offsets.len().saturating_sub(1);
    assert!(n == 0 || offsets[n] <= data.len());
    let ptr = SendPtr(data.as_mut_ptr());
    (0..n).into_par_iter().with_min_len(256).for_each(|i| {
        let p = ptr;
        let (a, b) = (offsets[i], offsets[i + 1]);
        // SAFETY: offsets are non-decreasing and end within data, so rows are disjoint.
        let row = unsafe { std::slice::from_raw_parts_mut(p.0.add(a), b - a) };
        f(i, row);
    });
}

/// Row access shared by the PPE matrix (diagonal first, then off-diagonals) and plain CSR.
trait Rows: Sync {
    fn n_rows(&self) -> usize;
    fn for_each_in_row(&self, i: usize, f: impl FnMut(u32, f64));
}

impl Rows for PpeMatrix {
    fn n_rows(&self) -> usize {
        self.rows()
    }
    #[inline(always)]
    fn for_each_in_row(&self, i: usize, mut f: impl FnMut(u32, f64)) {
        f(i as u32, self.diag[i]);
        for (j, v) in self.off.entries(i) {
            f(j, v);
        }
    }
}

impl Rows for Csr<(u32, f64)> {
    fn n_rows(&self) -> usize {
        self.rows()
    }
    #[inline(always)]
    fn for_each_in_row(&self, i: usize, mut f: impl FnMut(u32, f64)) {
        for &(j, v) in self.row(i) {
            f(j, v);
        }
    }
}

/// Per-thread sparse accumulator of the sparse matrix product: a row stamp and a position
/// per column of the product.
#[derive(Debug, Default)]
struct Accumulator {
    mark: Vec<u32>,
    pos: Vec<u32>,
}

#[derive(Debug, Default)]
struct SpgemmWorkspace {
    /// one accumulator per thread of the pool, taken by the thread's index: each lock is only
    /// ever taken by its own thread, which runs one block at a time, so it is never contended
    acc: Vec<Mutex<Accumulator>>,
    /// the rows of each block of a wave, before they are copied in place
    blocks: Vec<Vec<(u32, f64)>>,
    /// A P and Pᵀ A P (diagonal included) of the level being built: one pair for all levels,
    /// sized by the finest
    ap: Csr<(u32, f64)>,
    rap: Csr<(u32, f64)>,
    /// the spectral radius estimate's scratch
    lanczos: LanczosScratch,
}

impl Clone for SpgemmWorkspace {
    /// The products and the Lanczos scratch are copied; the accumulators and block buffers,
    /// scratch rebuilt by the next product, start empty (a `Mutex` is not `Clone`).
    fn clone(&self) -> Self {
        SpgemmWorkspace {
            acc: Vec::new(),
            blocks: Vec::new(),
            ap: self.ap.clone(),
            rap: self.rap.clone(),
            lanczos: self.lanczos.clone(),
        }
    }
}

/// Most rows in one block of the sparse product.
const SPGEMM_BLOCK: usize = 1024;
/// Blocks of a wave per thread: the threads take a wave's blocks as they come free, so that
/// a slow block does not hold the other thread idle (with one block a thread a wave, as until
/// 2026-12-14, the 2D product A P at 171,408 rows took 108–148 ms on one thread and 146–171 ms
/// on two inside the engine).
const SPGEMM_BLOCKS_PER_THREAD: usize = 4;

/// out = A B (`n_cols` columns), in waves of [`SPGEMM_BLOCKS_PER_THREAD`] blocks per thread:
/// each block's rows are formed into the block's own buffer with the sparse accumulator of
/// the thread that takes it, then the wave's blocks are copied in place at the end of `out`.
/// The buffers hold one wave, not the whole product, so the product is held once (plus a
/// wave). A block has at most [`SPGEMM_BLOCK`] rows, fewer for a small product, so that even
/// a coarse level's product is shared among the threads. A row's entries come in the order of
/// first occurrence and are summed in a fixed order, so the result depends neither on the
/// blocks nor on which thread forms them (nor on the number of threads).
fn spgemm<A: Rows, B: Rows>(
    a: &A,
    b: &B,
    n_cols: usize,
    ws: &mut SpgemmWorkspace,
    out: &mut Csr<(u32, f64)>,
) {
    let n = a.n_rows();
    let threads = rayon::current_num_threads().max(1);
    let per_wave = threads * SPGEMM_BLOCKS_PER_THREAD;
    let block = n.div_ceil(per_wave).clamp(64, SPGEMM_BLOCK);
    assert!(n < u32::MAX as usize, "spgemm: row stamps are u32");
    if ws.acc.len() < threads {
        ws.acc.resize_with(threads, Default::default);
    }
    if ws.blocks.len() < per_wave {
        ws.blocks.resize_with(per_wave, Default::default);
    }
    // the row stamps (i + 1) are unique within one product: the marks are reset once per call
    ws.acc[..threads].par_iter_mut().for_each(|acc| {
        let acc = acc.get_mut().expect("an accumulator's lock was poisoned");
        acc.mark.clear();
        acc.mark.resize(n_cols, 0);
        acc.pos.resize(n_cols, 0);
    });
    out.offsets.resize(n + 1, 0);
    out.offsets[0] = 0;
    out.data.clear();
    let accs = &ws.acc[..threads];
    let mut row0 = 0;
    while row0 < n {
        let wave_end = (row0 + per_wave * block).min(n);
        let blocks = (wave_end - row0).div_ceil(block);
        out.offsets[row0 + 1..wave_end + 1]
            .par_chunks_mut(block)
            .zip(ws.blocks[..blocks].par_iter_mut())
            .enumerate()
            .with_max_len(1)
            .for_each(|(bi, (counts, buf))| {
                let t = rayon::current_thread_index().unwrap_or(0) % threads;
                let mut acc = accs[t].lock().expect("an accumulator's lock was poisoned");
                let Accumulator { mark, pos } = &mut *acc;
                buf.clear();
                for (k, c) in counts.iter_mut().enumerate() {
                    let i = row0 + bi * block + k;
                    let stamp = (i + 1) as u32;
                    let start = buf.len();
                    a.for_each_in_row(i, |kk, av| {
                        b.for_each_in_row(kk as usize, |j, bv| {
                            let ju = j as usize;
                            if mark[ju] != stamp {
                                mark[ju] = stamp;
                                pos[ju] = (buf.len() - start) as u32;
                                buf.push((j, av * bv));
                            } else {
                                buf[start + pos[ju] as usize].1 += av * bv;
                            }
                        })
                    });
                    *c = buf.len() - start;
                }
            });
        for i in row0..wave_end {
            out.offsets[i + 1] += out.offsets[i];
        }
        let total = out.offsets[wave_end];
        if out.data.capacity() < total {
            // grow once to the size this rate of entries per row predicts for all n rows
            // (+10 %), not by doubling: the product is the largest buffer of the setup
            let predicted = (total as f64 * n as f64 / wave_end as f64 * 1.1) as usize + 64;
            out.data.reserve_exact(predicted.max(total) - out.data.len());
        }
        let ptr = SendPtr(out.data.as_mut_ptr());
        let offsets = &out.offsets;
        ws.blocks[..blocks].par_iter().enumerate().for_each(|(bi, buf)| {
            let p = ptr;
            let s = offsets[row0 + bi * block];
            assert_eq!(offsets[(row0 + (bi + 1) * block).min(n)] - s, buf.len());
            // SAFETY: the blocks' ranges [s, s + len) are disjoint and within the capacity
            // (total ≤ capacity, reserved above); the bytes are plain (u32, f64) pairs.
            unsafe { std::ptr::copy_nonoverlapping(buf.as_ptr(), p.0.add(s), buf.len()) };
        });
        // SAFETY: every entry below `total` is now written: those of earlier waves, and this
        // wave's blocks, which cover [offsets[row0], total) exactly (asserted per block).
        unsafe { out.data.set_len(total) };
        row0 = wave_end;
    }
    // not trimmed: `out` is shared by the levels (the finest sets its size)
}

/// out = pᵀ (p has `n_cols` columns); serial counting sort, rows of out in increasing i.
fn transpose(p: &Csr<(u32, f64)>, n_cols: usize, out: &mut Csr<(u32, f64)>, cursor: &mut Vec<usize>) {
    out.offsets.clear();
    out.offsets.resize(n_cols + 1, 0);
    for &(j, _) in &p.data[..p.offsets[p.rows()]] {
        out.offsets[j as usize + 1] += 1;
    }
    for j in 0..n_cols {
        out.offsets[j + 1] += out.offsets[j];
    }
    crate::csr::trim_to_headroom(&mut out.data, out.offsets[n_cols]);
    out.data.resize(out.offsets[n_cols], (0, 0.0));
    cursor.clear();
    cursor.extend_from_slice(&out.offsets[..n_cols]);
    for i in 0..p.rows() {
        for &(j, v) in p.row(i) {
            let c = &mut cursor[j as usize];
            out.data[*c] = (i as u32, v);
            *c += 1;
        }
    }
}

/// Splits a square CSR matrix (diagonal included) into the PPE layout.
fn split_diagonal(full: &Csr<(u32, f64)>, out: &mut PpeMatrix) {
    let n = full.rows();
    out.diag.resize(n, 0.0);
    out.diag.par_iter_mut().enumerate().with_min_len(256).for_each(|(i, d)| {
        *d = full.row(i).iter().find(|e| e.0 as usize == i).map_or(0.0, |e| e.1);
    });
    out.off.rebuild(
        n,
        |i| full.row(i).iter().filter(|e| e.0 as usize != i).count(),
        |i, cols, vals| {
            let mut k = 0;
            for &(j, v) in full.row(i) {
                if j as usize != i {
                    (cols[k], vals[k]) = (j, v);
                    k += 1;
                }
            }
        },
    );
}

/// out = b − A x
fn residual(a: CycleMatrix<'_>, b: &[f64], x: &[f64], out: &mut [f64]) {
    out.par_iter_mut().enumerate().with_min_len(min_len(a.rows())).for_each(|(i, r)| {
        *r = b[i] - a.row_dot(i, x);
    });
}

/// x += w ∘ r
fn add_scaled(x: &mut [f64], w: &[f64], r: &[f64]) {
    let len = min_len(x.len());
    x.par_iter_mut().zip(w.par_iter().zip(r.par_iter())).with_min_len(len).for_each(
        |(x, (w, r))| *x += w * r,
    );
}

/// Gershgorin bound of ρ(D⁻¹A) = ρ(D^{-1/2} A D^{-1/2}); `sqrt_diag[i]` = √a_ii.
fn gershgorin_scaled(a: &PpeMatrix, sqrt_diag: &[f64]) -> f64 {
    max_of(a.rows(), |i| {
        let si = sqrt_diag[i];
        1.0 + a.off.entries(i).map(|(j, v)| v.abs() / sqrt_diag[j as usize]).sum::<f64>() / si
    })
}

/// Lanczos steps of [`spectral_radius_estimate`]. On the 2D dam break's PPE (13.6k particles)
/// the largest Ritz value after 5 / 10 / 20 / 40 / 100 steps was 1.177 / 1.262 / 1.3142 /
/// 1.3145 / 1.3145 on the fine level and 1.372 / 1.502 / 1.527 / 1.527 / 1.527 on the second
/// (Gershgorin bounds 2.09 and 2.21).
const LANCZOS_STEPS: usize = 12;

/// The estimate of ρ(D⁻¹A) the damping is set from: the Ritz value times this margin (it is a
/// lower bound of ρ), capped by the Gershgorin bound.
const RHO_MARGIN: f64 = 1.05;

/// Scratch of [`spectral_radius_estimate`], kept from one setup to the next: the three
/// Lanczos vectors, the tridiagonal's diagonal and off-diagonal, and dot-product partials.
#[derive(Clone, Debug, Default)]
struct LanczosScratch {
    q: [Vec<f64>; 3],
    alpha: Vec<f64>,
    beta: Vec<f64>,
    partials: Vec<f64>,
}

impl LanczosScratch {
    fn heap_bytes(&self) -> usize {
        use crate::csr::vec_bytes;
        self.q.iter().map(vec_bytes).sum::<usize>()
            + vec_bytes(&self.alpha)
            + vec_bytes(&self.beta)
            + vec_bytes(&self.partials)
    }
}

/// Estimate of ρ(D⁻¹A), D = diag(A): the largest Ritz value of `steps` Lanczos steps on the
/// pencil (A, D) — Lanczos on D⁻¹A in the D-inner product, which is the symmetric Lanczos of
/// D^{-1/2} A D^{-1/2} without its scalings — from a fixed pseudo-random start, capped by the
/// Gershgorin bound `gersh`. A Ritz value is never above ρ, and Lanczos reaches the end of the
/// spectrum in far fewer steps than the power method (whose Rayleigh quotient after 10 steps
/// was 12 % low on the dam break's matrix). Each step: v ← w/β; w = D⁻¹A v − β v_prev,
/// α = vᵀA v; w −= α v, β = ‖w‖_D. Deterministic: the same start on every run, each sum taken
/// in a fixed order.
fn spectral_radius_estimate(a: &PpeMatrix, gersh: f64, steps: usize, s: &mut LanczosScratch) -> f64 {
    use crate::linalg::{dot, sum_in_chunks};
    let n = a.rows();
    if n == 0 {
        return gersh;
    }
    for v in s.q.iter_mut() {
        v.resize(n, 0.0);
    }
    let LanczosScratch { q: [prev, cur, next], alpha, beta, partials } = s;
    alpha.clear();
    beta.clear();
    prev.iter_mut().for_each(|x| *x = 0.0);
    next.par_iter_mut().enumerate().with_min_len(256).for_each(|(i, x)| {
        // splitmix64 of the row index, mapped to [-1, 1)
        let mut z = (i as u64).wrapping_add(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        *x = (z >> 11) as f64 / (1u64 << 52) as f64 - 1.0;
    });
    let d = &a.diag;
    let mut b = sum_in_chunks(n, partials, |i| d[i] * next[i] * next[i]).sqrt();
    let mut b_prev = 0.0;
    for _ in 0..steps.max(1) {
        // v = w / β (the D-normalised new Lanczos vector), the old one into prev
        std::mem::swap(prev, cur);
        cur.par_iter_mut().zip(next.par_iter()).with_min_len(256).for_each(|(c, w)| *c = w / b);
        // w = D⁻¹ A v − β_prev v_prev (A v kept in w for α)
        let (c, p) = (&*cur, &*prev);
        next.par_iter_mut().enumerate().with_min_len(256).for_each(|(i, x)| {
            let mut s = d[i] * c[i];
            for (j, w) in a.off.entries(i) {
                s += w * c[j as usize];
            }
            *x = s;
        });
        let al = dot(c, next, partials);
        next.par_iter_mut().enumerate().with_min_len(256).for_each(|(i, x)| {
            *x = *x / d[i] - al * c[i] - b_prev * p[i];
        });
        alpha.push(al);
        b = sum_in_chunks(n, partials, |i| d[i] * next[i] * next[i]).sqrt();
        if b.is_nan() || b <= 1e-12 * al.abs() {
            break; // an invariant subspace: T's eigenvalues are exact
        }
        beta.push(b);
        b_prev = b;
    }
    largest_tridiagonal_eigenvalue(alpha, &beta[..alpha.len() - 1], gersh).min(gersh)
}

/// Largest eigenvalue of the symmetric tridiagonal matrix with diagonal `alpha` and
/// off-diagonal `beta` (one shorter), by bisection on the Sturm count (the number of
/// eigenvalues below x is the number of negative pivots of T − x I), on [0, hi] widened to
/// T's Gershgorin bound.
fn largest_tridiagonal_eigenvalue(alpha: &[f64], beta: &[f64], hi: f64) -> f64 {
    let m = alpha.len();
    let gersh_t = (0..m)
        .map(|i| alpha[i] + if i > 0 { beta[i - 1].abs() } else { 0.0 } + beta.get(i).map_or(0.0, |b| b.abs()))
        .fold(0.0, f64::max);
    let below = |x: f64| {
        let mut count = 0;
        let mut d = 1.0;
        for i in 0..m {
            let b2 = if i > 0 { beta[i - 1] * beta[i - 1] } else { 0.0 };
            d = alpha[i] - x - if i > 0 { b2 / d } else { 0.0 };
            if d == 0.0 {
                d = -1e-300;
            }
            if d < 0.0 {
                count += 1;
            }
        }
        count
    };
    let (mut lo, mut hi) = (0.0, hi.max(gersh_t));
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if below(mid) < m {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo <= 1e-12 * hi {
            break;
        }
    }
    hi
}

/// `dst` = `src`, reusing `dst`'s buffers.
fn copy_matrix(src: &PpeMatrix, dst: &mut PpeMatrix) {
    let n = src.rows();
    dst.diag.clear();
    dst.diag.extend_from_slice(&src.diag);
    dst.off.copy_rows_from(&src.off, n);
}

/// out = √diag
fn sqrt_diagonal(a: &PpeMatrix, out: &mut Vec<f64>) {
    out.resize(a.rows(), 0.0);
    out.par_iter_mut().zip(a.diag.par_iter()).with_min_len(256).for_each(|(s, d)| *s = d.sqrt());
}

/// Greedy aggregation (three passes, see the module doc). Returns the number of aggregates.
fn aggregate(a: &PpeMatrix, strong: &[bool], agg: &mut Vec<u32>) -> usize {
    let n = a.rows();
    let off = &a.off;
    agg.clear();
    agg.resize(n, UNAGG);
    let mut nc: u32 = 0;
    // pass 1: nodes whose whole strong neighbourhood is free
    for i in 0..n {
        if agg[i] != UNAGG {
            continue;
        }
        let (s, e) = (off.offsets()[i], off.offsets()[i + 1]);
        let mut has_strong = false;
        let mut free = true;
        for k in s..e {
            if strong[k] {
                has_strong = true;
                if agg[off.cols()[k] as usize] != UNAGG {
                    free = false;
                    break;
                }
            }
        }
        if !has_strong || !free {
            continue;
        }
        agg[i] = nc;
        for k in s..e {
            if strong[k] {
                agg[off.cols()[k] as usize] = nc;
            }
        }
        nc += 1;
    }
    // pass 2: join the pass-1 aggregate of the strongest neighbour
    for i in 0..n {
        if agg[i] != UNAGG {
            continue;
        }
        let (mut best, mut best_w) = (UNAGG, 0.0);
        for k in off.offsets()[i]..off.offsets()[i + 1] {
            if strong[k] {
                let (j, v) = (off.cols()[k], off.vals[k]);
                let g = agg[j as usize];
                if g & PASS2 == 0 && v.abs() > best_w {
                    best = g;
                    best_w = v.abs();
                }
            }
        }
        if best != UNAGG {
            agg[i] = best | PASS2;
        }
    }
    for g in agg.iter_mut() {
        if *g != UNAGG {
            *g &= !PASS2;
        }
    }
    // pass 3: what is left, with its free strong neighbours
    for i in 0..n {
        if agg[i] != UNAGG {
            continue;
        }
        let (s, e) = (off.offsets()[i], off.offsets()[i + 1]);
        if !(s..e).any(|k| strong[k]) {
            continue; // isolated: left to the smoother
        }
        agg[i] = nc;
        for k in s..e {
            let j = off.cols()[k] as usize;
            if strong[k] && agg[j] == UNAGG {
                agg[j] = nc;
            }
        }
        nc += 1;
    }
    nc as usize
}

/// One level of the hierarchy that has a coarser level below it.
#[derive(Clone, Debug, Default)]
struct Level {
    /// the smoother's damping ω on this level, and ω / a_ii
    omega: f64,
    wdinv: Vec<f64>,
    /// strength mask aligned with `a.off.data`
    strong: Vec<bool>,
    agg: Vec<u32>,
    /// prolongator (fine rows, coarse columns) and its transpose
    p: Csr<(u32, f64)>,
    r: Csr<(u32, f64)>,
    cursor: Vec<usize>,
    /// cycle vectors: fine residual, coarse right-hand side and correction
    tmp: Vec<f64>,
    bc: Vec<f64>,
    xc: Vec<f64>,
}

/// The coarsest level's solver: dense Cholesky, or damped Jacobi sweeps when too large.
#[derive(Clone, Debug, Default)]
struct Coarsest {
    n: usize,
    dense: bool,
    /// row-major lower-triangular Cholesky factor
    l: Vec<f64>,
    y: Vec<f64>,
    wdinv: Vec<f64>,
    tmp: Vec<f64>,
    sweeps: usize,
    /// the level's matrix and its f32 values for the Jacobi sweeps (when not factorised): a
    /// copy, since the coarsest level can be the fine one, whose matrix changes between setups
    mat: PpeMatrix,
    vals: Vec<f32>,
}

impl Coarsest {
    fn setup(&mut self, a: &PpeMatrix, params: &AmgParams) {
        let n = a.rows();
        self.n = n;
        self.dense = n <= params.max_dense;
        self.y.resize(n, 0.0);
        if self.dense {
            self.l.clear();
            self.l.resize(n * n, 0.0);
            let l = &mut self.l;
            for i in 0..n {
                l[i * n + i] = a.diag[i];
                for (j, v) in a.off.entries(i) {
                    if (j as usize) < i {
                        l[i * n + j as usize] = v;
                    }
                }
            }
            for j in 0..n {
                let d = l[j * n + j] - l[j * n..j * n + j].iter().map(|v| v * v).sum::<f64>();
                // a non-positive pivot would mean a singular coarse matrix: keep the factor SPD
                let d = if d > 1e-13 * a.diag[j] { d } else { a.diag[j] }.sqrt();
                l[j * n + j] = d;
                for i in j + 1..n {
                    let s: f64 =
                        l[i * n..i * n + j].iter().zip(&l[j * n..j * n + j]).map(|(p, q)| p * q).sum();
                    l[i * n + j] = (l[i * n + j] - s) / d;
                }
            }
        } else {
            sqrt_diagonal(a, &mut self.tmp);
            let omega = params.omega * (2.0 / gershgorin_scaled(a, &self.tmp)).min(1.0);
            self.wdinv.resize(n, 0.0);
            self.wdinv.par_iter_mut().zip(a.diag.par_iter()).for_each(|(w, d)| *w = omega / d);
            self.tmp.resize(n, 0.0);
            self.sweeps = params.coarse_sweeps.max(1);
            copy_matrix(a, &mut self.mat);
            round_values(&self.mat, &mut self.vals);
        }
    }

    fn solve(&mut self, b: &[f64], x: &mut [f64]) {
        let n = self.n;
        if self.dense {
            let l = &self.l;
            let y = &mut self.y;
            for i in 0..n {
                let row = &l[i * n..i * n + i];
                let s: f64 = row.iter().zip(&y[..i]).map(|(p, q)| p * q).sum();
                y[i] = (b[i] - s) / l[i * n + i];
            }
            for i in (0..n).rev() {
                let mut s = y[i];
                for k in i + 1..n {
                    s -= l[k * n + i] * x[k];
                }
                x[i] = s / l[i * n + i];
            }
        } else {
            x.par_iter_mut().zip(b.par_iter().zip(self.wdinv.par_iter())).for_each(|(x, (b, w))| {
                *x = w * b
            });
            let a = CycleMatrix::new(&self.mat, &self.vals);
            for _ in 1..self.sweeps {
                residual(a, b, x, &mut self.tmp);
                add_scaled(x, &self.wdinv, &self.tmp);
            }
        }
    }
}

/// Smoothed-aggregation AMG hierarchy; [`Amg::apply`] is one symmetric V-cycle.
#[derive(Clone, Debug, Default)]
pub struct Amg {
    pub params: AmgParams,
    /// levels that have a coarser level (active: the first `n_levels − 1`)
    levels: Vec<Level>,
    /// coarse matrices: `mats[l]` is the matrix of level l + 1
    mats: Vec<PpeMatrix>,
    /// the f32 values the cycle reads on each level that has a coarser one: `cycle[0]` of the
    /// fine matrix (reloaded by [`Amg::load_operator`]), `cycle[l]` of `mats[l − 1]`
    cycle: Vec<Vec<f32>>,
    n_levels: usize,
    coarse: Coarsest,
    ws: SpgemmWorkspace,
    /// the fine prolongator's other buffer, for [`Amg::remap_fine_rows`]
    p_spare: Csr<(u32, f64)>,
    fine_rows: usize,
    fine_nnz: usize,
}

impl Amg {
    pub fn new(params: AmgParams) -> Self {
        Amg { params, ..Default::default() }
    }

    /// Heap bytes of the hierarchy by part: (prolongators and restrictions, coarse matrices
    /// in f64, the cycle's f32 copies, setup scratch (A P, Pᵀ A P, the product's
    /// accumulators, aggregation), cycle vectors and the coarsest solver).
    pub fn heap_bytes(&self) -> [(&'static str, usize); 5] {
        use crate::csr::vec_bytes;
        let mut transfer = 0;
        let mut scratch = 0;
        let mut vectors = 0;
        for l in &self.levels {
            transfer += l.p.heap_bytes() + l.r.heap_bytes();
            scratch += vec_bytes(&l.strong) + vec_bytes(&l.agg) + vec_bytes(&l.cursor);
            vectors += vec_bytes(&l.wdinv) + vec_bytes(&l.tmp) + vec_bytes(&l.bc) + vec_bytes(&l.xc);
        }
        scratch += self.ws.ap.heap_bytes() + self.ws.rap.heap_bytes() + self.ws.lanczos.heap_bytes();
        for a in &self.ws.acc {
            let a = a.lock().expect("an accumulator's lock was poisoned");
            scratch += vec_bytes(&a.mark) + vec_bytes(&a.pos);
        }
        scratch += self.ws.blocks.iter().map(vec_bytes).sum::<usize>();
        let coarse_f64: usize = self.mats.iter().map(|m| vec_bytes(&m.diag) + m.off.heap_bytes()).sum();
        let cycle_f32: usize = self.cycle.iter().map(vec_bytes).sum();
        let c = &self.coarse;
        vectors += vec_bytes(&c.l) + vec_bytes(&c.y) + vec_bytes(&c.wdinv) + vec_bytes(&c.tmp)
            + vec_bytes(&c.mat.diag) + c.mat.off.heap_bytes() + vec_bytes(&c.vals);
        [
            ("amg prolongators and restrictions", transfer),
            ("amg coarse matrices (f64)", coarse_f64),
            ("amg cycle copies (f32)", cycle_f32),
            ("amg setup scratch", scratch),
            ("amg vectors and coarsest solver", vectors),
        ]
    }

    /// Builds the hierarchy for `a`, reusing the buffers of the previous setup.
    pub fn setup(&mut self, a0: &PpeMatrix) {
        let params = self.params;
        self.fine_rows = a0.rows();
        self.fine_nnz = a0.rows() + a0.off.offsets().last().copied().unwrap_or(0);
        let mut nl = 0; // levels with a prolongator
        loop {
            if self.mats.len() <= nl {
                self.mats.push(PpeMatrix::default());
            }
            if self.levels.len() <= nl {
                self.levels.push(Level::default());
            }
            let (done, todo) = self.mats.split_at_mut(nl);
            let a = if nl == 0 { a0 } else { &done[nl - 1] };
            if a.rows() <= params.coarse_size || nl + 1 >= params.max_levels {
                break;
            }
            if !build_level(a, &mut self.levels[nl], &mut todo[0], &mut self.ws, &params) {
                break;
            }
            nl += 1;
        }
        self.n_levels = nl + 1;
        let a = if nl == 0 { a0 } else { &self.mats[nl - 1] };
        self.coarse.setup(a, &params);
        if self.cycle.len() < self.n_levels {
            self.cycle.resize_with(self.n_levels, Default::default);
        }
        round_values(a0, &mut self.cycle[0]);
        for l in 1..nl {
            round_values(&self.mats[l - 1], &mut self.cycle[l]);
        }
    }

    /// Makes `a` the fine matrix the cycle smooths with, keeping the coarse levels: for a
    /// hierarchy kept from an earlier matrix of the same rows (see [`AmgPcg::solve_reusing`]).
    /// The smoother's ω D⁻¹ is taken from `a`'s diagonal (with the level's ω of the setup).
    pub fn load_operator(&mut self, a: &PpeMatrix) {
        assert_eq!(a.rows(), self.fine_rows, "Amg::load_operator: the rows changed");
        if self.n_levels > 1 {
            round_values(a, &mut self.cycle[0]);
            let lvl = &mut self.levels[0];
            let omega = lvl.omega;
            lvl.wdinv.resize(a.rows(), 0.0);
            lvl.wdinv.par_iter_mut().zip(a.diag.par_iter()).with_min_len(256).for_each(|(w, d)| {
                *w = omega / d
            });
        }
    }

    /// True when the hierarchy has a coarse level, so that [`Amg::remap_fine_rows`] applies.
    pub fn has_coarse_levels(&self) -> bool {
        self.n_levels > 1
    }

    /// Keeps the coarse levels for a matrix `a` whose unknowns are not those of the last
    /// solve: `old_of_new[r]` is the row the unknown of new row r had then, or `u32::MAX` if it
    /// was none. Row r of the fine prolongator becomes the old row's (an unknown new to the
    /// system takes that of its most strongly coupled neighbour which had one); the
    /// restriction is transposed anew, then `a` is loaded as by [`Amg::load_operator`]. The
    /// cycle stays symmetric positive definite (pre- and post-smoothing with the same `a`,
    /// restriction = prolongatorᵀ), so only the iteration count can suffer — the rule of
    /// [`AmgPcg::solve_reusing`] rebuilds when it does. It suits a free surface that moves by
    /// a few particles per step (the test: a ragged top band shifted by one column, within
    /// 1.25 × (+2) of a fresh hierarchy's iterations); the coarse matrices stay Galerkin
    /// products of the old matrix, so a change across the domain costs more (measured: a line of
    /// 60 Dirichlet nodes through a 60 × 60 grid turned unknowns, 34 iterations against 17).
    /// Needs [`Amg::has_coarse_levels`].
    pub fn remap_fine_rows(&mut self, a: &PpeMatrix, old_of_new: &[u32]) {
        assert!(self.has_coarse_levels(), "Amg::remap_fine_rows without a coarse level");
        let n = a.rows();
        assert_eq!(old_of_new.len(), n, "Amg::remap_fine_rows: one old row per new row");
        let nc = self.mats[0].rows();
        let lvl = &mut self.levels[0];
        let old = &lvl.p;
        let old_rows = old.rows();
        let old_row = |r: usize| {
            let o = old_of_new[r];
            (o != UNAGG && (o as usize) < old_rows).then_some(o as usize)
        };
        // a new unknown interpolates as its most strongly coupled neighbour with a row does
        // (joins its aggregates, as pass 2 of the aggregation would): left out of the coarse
        // space, a band of new unknowns would be reached by the smoother alone
        let kept = |r: usize| {
            old_row(r).or_else(|| {
                let mut best = (0.0, None);
                for (j, v) in a.off.entries(r) {
                    if let Some(o) = old_row(j as usize) {
                        if v.abs() > best.0 && !old.row(o).is_empty() {
                            best = (v.abs(), Some(o));
                        }
                    }
                }
                best.1
            })
        };
        self.p_spare.rebuild(n, |r| kept(r).map_or(0, |o| old.row(o).len()), |r, out| {
            if let Some(o) = kept(r) {
                out.copy_from_slice(old.row(o));
            }
        });
        std::mem::swap(&mut lvl.p, &mut self.p_spare);
        transpose(&lvl.p, nc, &mut lvl.r, &mut lvl.cursor);
        lvl.tmp.resize(n, 0.0);
        self.fine_rows = n;
        self.fine_nnz = n + a.off.offsets()[n];
        self.load_operator(a);
    }

    /// (rows, nonzeros) of each level, fine first (diagnostics).
    pub fn hierarchy(&self) -> Vec<(usize, usize)> {
        let mut v = vec![(self.fine_rows, self.fine_nnz)];
        for m in &self.mats[..self.n_levels - 1] {
            v.push((m.rows(), m.rows() + m.off.offsets().last().copied().unwrap_or(0)));
        }
        v
    }

    /// Operator complexity Σ nnz(A_l) / nnz(A_0).
    pub fn operator_complexity(&self) -> f64 {
        let h = self.hierarchy();
        h.iter().map(|l| l.1 as f64).sum::<f64>() / h[0].1.max(1) as f64
    }

    /// x = M⁻¹ b: one V(ν, ν) cycle from a zero initial guess, smoothing on the fine level
    /// with `a`, which must be the matrix of the last [`Amg::setup`], [`Amg::load_operator`] or
    /// [`Amg::remap_fine_rows`]: the cycle reads its columns beside the f32 values rounded
    /// from it then (checked by the number of entries).
    pub fn apply(&mut self, a: &PpeMatrix, b: &[f64], x: &mut [f64]) {
        self.cycle_from(a, b, x, None);
    }

    /// As [`Amg::apply`], returning b·x (summed as [`crate::linalg::dot`] sums it), fused into
    /// the cycle's last pass.
    pub fn apply_dot(&mut self, a: &PpeMatrix, b: &[f64], x: &mut [f64], partials: &mut Vec<f64>) -> f64 {
        self.cycle_from(a, b, x, Some(partials))
    }

    /// The V-cycle of [`Amg::apply`] (the coarsest solve alone without a coarse level), with
    /// b·x when `partials` is given (0 otherwise).
    fn cycle_from(&mut self, a: &PpeMatrix, b: &[f64], x: &mut [f64], partials: Option<&mut Vec<f64>>) -> f64 {
        assert_eq!(a.rows(), self.fine_rows, "Amg::apply before Amg::setup");
        let nl = self.n_levels - 1;
        if nl == 0 {
            self.coarse.solve(b, x);
            return partials.map_or(0.0, |p| crate::linalg::dot(b, x, p));
        }
        let fine = CycleMatrix::new(a, &self.cycle[0]);
        let (mats, vals) = (&self.mats[..nl], &self.cycle[1..nl]);
        vcycle(&mut self.levels[..nl], fine, mats, vals, &mut self.coarse, self.params.sweeps, b, x, partials)
    }
}

/// Builds the prolongator of level `a` and the next (Galerkin) matrix. Returns false when the
/// coarsening does not reduce the size enough (`a` is then the coarsest level).
fn build_level(
    a: &PpeMatrix,
    lvl: &mut Level,
    next: &mut PpeMatrix,
    ws: &mut SpgemmWorkspace,
    params: &AmgParams,
) -> bool {
    let n = a.rows();
    sqrt_diagonal(a, &mut lvl.tmp);
    let sqrt_diag = &lvl.tmp;
    let gersh = gershgorin_scaled(a, sqrt_diag);
    let rho = (RHO_MARGIN
        * spectral_radius_estimate(a, gersh, LANCZOS_STEPS, &mut ws.lanczos))
    .min(gersh);
    let omega = params.omega * 2.0 / rho;
    lvl.omega = omega;
    lvl.wdinv.resize(n, 0.0);
    lvl.wdinv.par_iter_mut().zip(a.diag.par_iter()).with_min_len(256).for_each(|(w, d)| {
        *w = omega / d
    });
    // strength of connection
    let theta = params.strength;
    let nnz = a.off.offsets()[n];
    lvl.strong.clear();
    lvl.strong.resize(nnz, false);
    par_row_slices(a.off.offsets(), &mut lvl.strong, |i, s| {
        let ti = theta * sqrt_diag[i];
        for (sk, (j, v)) in s.iter_mut().zip(a.off.entries(i)) {
            *sk = v.abs() >= ti * sqrt_diag[j as usize];
        }
    });
    let nc = aggregate(a, &lvl.strong, &mut lvl.agg);
    if nc == 0 || nc as f64 > 0.9 * n as f64 {
        return false;
    }
    // smoothed prolongator P = (I − ω D⁻¹ A_F) P0
    let (agg, strong) = (&lvl.agg, &lvl.strong);
    let offs = a.off.offsets();
    lvl.p.rebuild(
        n,
        |i| {
            let gi = agg[i];
            if gi == UNAGG {
                return 0;
            }
            let (cols, _) = a.off.row(i);
            let st = &strong[offs[i]..offs[i + 1]];
            let mut count = 1;
            for k in 0..cols.len() {
                if !st[k] {
                    continue;
                }
                let g = agg[cols[k] as usize];
                if g == UNAGG || g == gi {
                    continue;
                }
                if (0..k).any(|q| st[q] && agg[cols[q] as usize] == g) {
                    continue;
                }
                count += 1;
            }
            count
        },
        |i, out| {
            if out.is_empty() {
                return;
            }
            let gi = agg[i];
            let (cols, vals) = a.off.row(i);
            let st = &strong[offs[i]..offs[i + 1]];
            let scale = omega / a.diag[i];
            let mut lumped = a.diag[i];
            for k in 0..cols.len() {
                if !st[k] {
                    lumped += vals[k];
                }
            }
            out[0] = (gi, 1.0 - scale * lumped);
            let mut len = 1;
            for k in 0..cols.len() {
                if !st[k] {
                    continue;
                }
                let (j, v) = (cols[k], vals[k]);
                let g = agg[j as usize];
                if g == UNAGG {
                    continue;
                }
                let w = -scale * v;
                match out[..len].iter_mut().find(|e| e.0 == g) {
                    Some(e) => e.1 += w,
                    None => {
                        out[len] = (g, w);
                        len += 1;
                    }
                }
            }
            debug_assert_eq!(len, out.len());
        },
    );
    transpose(&lvl.p, nc, &mut lvl.r, &mut lvl.cursor);
    let (mut ap, mut rap) = (std::mem::take(&mut ws.ap), std::mem::take(&mut ws.rap));
    spgemm(a, &lvl.p, nc, ws, &mut ap);
    spgemm(&lvl.r, &ap, nc, ws, &mut rap);
    split_diagonal(&rap, next);
    (ws.ap, ws.rap) = (ap, rap);
    lvl.tmp.resize(n, 0.0);
    lvl.bc.resize(nc, 0.0);
    lvl.xc.resize(nc, 0.0);
    true
}

/// x = V-cycle(b) on the level of matrix `a`; `levels[0]` is this level (if not the
/// coarsest), `coarser` the matrices of the levels below it (the coarsest last) and
/// `coarser_vals` the f32 values of those that have a level below them. With `partials`, also returns b·x, summed per
/// fixed chunk of [`crate::linalg::CHUNK`] rows as [`crate::linalg::dot`] sums it (CG's r·z, fused into the
/// last pass); without, returns 0.
///
/// The last smoothing sweep is fused with the pass next to it, so that a V(1, 1) cycle
/// sweeps its level five times (each a parallel loop): (1) the first pre-smoothing sweep from
/// x = 0, x = ω D⁻¹ b, and (2) its residual tmp = b − A x (x stored rather than formed inside
/// the residual's gathers: one more vector pass, one gather fewer per matrix entry, measured
/// 254 → 211 µs for the pair on the 10,658-row MPS Laplacian, one thread); (3) the
/// restriction; (4) the prolongation y = x + P x_c into `tmp`; (5) the last post-smoothing
/// sweep from y into the output, x = y + ω D⁻¹ (b − A y). The operator is the same as with
/// the sweeps apart (the same arithmetic in the same order per row).
#[allow(clippy::too_many_arguments)]
fn vcycle(
    levels: &mut [Level],
    a: CycleMatrix<'_>,
    coarser: &[PpeMatrix],
    coarser_vals: &[Vec<f32>],
    coarse: &mut Coarsest,
    sweeps: usize,
    b: &[f64],
    x: &mut [f64],
    partials: Option<&mut Vec<f64>>,
) -> f64 {
    let Some((cur, rest)) = levels.split_first_mut() else {
        coarse.solve(b, x);
        return match partials {
            Some(partials) => crate::linalg::dot(b, x, partials),
            None => 0.0,
        };
    };
    let n = a.rows();
    let Level { wdinv, p, r, tmp, bc, xc, .. } = cur;
    let wdinv = &*wdinv;
    // pre-smoothing from x = 0: the first sweep x = ω D⁻¹ b, then its residual (stored
    // rather than read inside the residual's gathers as ω_j D⁻¹_j b_j: one more pass over
    // the vector, one gather fewer per entry)
    x.par_iter_mut().zip(b.par_iter().zip(wdinv.par_iter())).with_min_len(min_len(n)).for_each(
        |(x, (b, w))| *x = w * b,
    );
    residual(a, b, x, tmp);
    for _ in 1..sweeps {
        add_scaled(x, wdinv, tmp);
        residual(a, b, x, tmp);
    }
    // coarse-grid correction
    // restriction: parallel exactly when this level's sweeps are, in pieces of 64 coarse rows
    bc.par_iter_mut().enumerate().with_min_len(piece_len(n, PAR_ROWS, 64)).for_each(|(ci, v)| {
        *v = r.row(ci).iter().map(|&(i, w)| w * tmp[i as usize]).sum();
    });
    if rest.is_empty() {
        coarse.solve(bc, xc);
    } else {
        let next = CycleMatrix::new(&coarser[0], &coarser_vals[0]);
        vcycle(rest, next, &coarser[1..], &coarser_vals[1..], coarse, sweeps, bc, xc, None);
    }
    // prolongation y = x + P x_c, into tmp (free after the restriction)
    let (xc, x_pre) = (&*xc, &*x);
    tmp.par_iter_mut().enumerate().with_min_len(min_len(n)).for_each(|(i, yi)| {
        let mut s = x_pre[i];
        for &(c, w) in p.row(i) {
            s += w * xc[c as usize];
        }
        *yi = s;
    });
    // post-smoothing: all sweeps but the last in place on y (x as the residual buffer) ...
    for _ in 1..sweeps {
        residual(a, b, tmp, x);
        add_scaled(tmp, wdinv, x);
    }
    // ... and the last from y into x
    let y = &*tmp;
    let last = |i: usize| y[i] + wdinv[i] * (b[i] - a.row_dot(i, y));
    match partials {
        Some(partials) => crate::linalg::fill_and_dot(x, b, PAR_ROWS, partials, last),
        None => {
            x.par_iter_mut().enumerate().with_min_len(min_len(n)).for_each(|(i, xi)| *xi = last(i));
            0.0
        }
    }
}

impl Preconditioner for Amg {
    fn apply(&mut self, a: &PpeMatrix, r: &[f64], z: &mut [f64]) {
        Amg::apply(self, a, r, z);
    }

    fn apply_dot(&mut self, a: &PpeMatrix, r: &[f64], z: &mut [f64], partials: &mut Vec<f64>) -> f64 {
        Amg::apply_dot(self, a, r, z, partials)
    }
}

/// How the unknowns of a solve relate to those of the last one (see
/// [`AmgPcg::solve_reusing`]).
#[derive(Clone, Copy, Debug)]
pub enum FineRows<'a> {
    /// The same unknowns in the same order.
    Same,
    /// Other unknowns: `old_of_new[r]` is the last solve's row of new row r's unknown, or
    /// `u32::MAX` if it was none (see [`Amg::remap_fine_rows`]).
    Remapped(&'a [u32]),
    /// Unrelated unknowns (reordered or renumbered particles): the hierarchy is rebuilt.
    New,
}

/// Conjugate gradients preconditioned by one SA-AMG V-cycle per iteration.
#[derive(Clone, Debug, Default)]
pub struct AmgPcg {
    pub amg: Amg,
    cg: Cg,
    /// Wall seconds spent building hierarchies since the last [`AmgPcg::take_setup_seconds`].
    setup_seconds: f64,
    /// Solves since the hierarchy was built, and the iterations of the first of them.
    since_setup: usize,
    iterations_at_setup: usize,
    last_iterations: usize,
}

impl AmgPcg {
    pub fn new(params: AmgParams) -> Self {
        AmgPcg { amg: Amg::new(params), ..Default::default() }
    }

    /// Heap bytes of the CG work vectors.
    pub fn cg_heap_bytes(&self) -> usize {
        self.cg.heap_bytes()
    }

    /// Seconds spent in [`Amg::setup`] since the last call (and resets the count).
    pub fn take_setup_seconds(&mut self) -> f64 {
        std::mem::take(&mut self.setup_seconds)
    }

    /// Builds the hierarchy for `a` then solves A x = b to ‖b − A x‖ ≤ tol ‖b‖; `x` holds the
    /// initial guess on entry. Same contract as [`super::Pcg::solve`].
    pub fn solve(
        &mut self,
        a: &PpeMatrix,
        b: &[f64],
        x: &mut [f64],
        tol: f64,
        max_iterations: usize,
    ) -> SolveStats {
        self.solve_reusing(a, b, x, tol, max_iterations, FineRows::New, 0)
    }

    /// As [`AmgPcg::solve`], but keeps the hierarchy of an earlier solve when `same_rows` (the
    /// unknowns are the same particles in the same order, so the old prolongators still map
    /// the right rows), it was built at most `max_reuse` solves ago, and the last solve took
    /// no more than 1.25 × (+2) the iterations of the first solve on it. A stale hierarchy is
    /// still a symmetric positive definite preconditioner (the V-cycle smooths with the
    /// current matrix; its coarse levels are Galerkin products of the old one), so only the
    /// iteration count can suffer, and the last rule rebuilds when it does.
    #[allow(clippy::too_many_arguments)]
    pub fn solve_reusing(
        &mut self,
        a: &PpeMatrix,
        b: &[f64],
        x: &mut [f64],
        tol: f64,
        max_iterations: usize,
        rows: FineRows<'_>,
        max_reuse: usize,
    ) -> SolveStats {
        let keepable = match rows {
            FineRows::Same => self.amg.n_levels > 0 && self.amg.fine_rows == a.rows(),
            FineRows::Remapped(m) => self.amg.has_coarse_levels() && m.len() == a.rows(),
            FineRows::New => false,
        };
        let slow = 4 * self.last_iterations > 5 * self.iterations_at_setup + 8;
        let rebuild = !(keepable && self.since_setup < max_reuse && !slow);
        if rebuild {
            let t = std::time::Instant::now();
            self.amg.setup(a);
            self.setup_seconds += t.elapsed().as_secs_f64();
            self.since_setup = 0;
        } else if let FineRows::Remapped(old_of_new) = rows {
            self.amg.remap_fine_rows(a, old_of_new);
        } else {
            self.amg.load_operator(a);
        }
        let stats = self.cg.solve(a, b, x, tol, max_iterations, &mut self.amg);
        if rebuild {
            self.iterations_at_setup = stats.iterations;
        }
        self.since_setup += 1;
        self.last_iterations = stats.iterations;
        stats
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::ppe::solver::tests::random_ppe;
    use crate::ppe::Pcg;
    use std::time::Instant;

    /// 5-point Laplacian on an nx × ny grid: Neumann on the sides and the bottom, Dirichlet
    /// (p = 0) just above the top row.
    fn poisson5(nx: usize, ny: usize) -> PpeMatrix {
        let n = nx * ny;
        let idx = |i: usize, j: usize| (j * nx + i) as u32;
        let neighbours = |k: usize| {
            let (i, j) = (k % nx, k / nx);
            let mut v = [(0u32, 0.0f64); 4];
            let mut m = 0;
            if i > 0 {
                v[m] = (idx(i - 1, j), -1.0);
                m += 1;
            }
            if i + 1 < nx {
                v[m] = (idx(i + 1, j), -1.0);
                m += 1;
            }
            if j > 0 {
                v[m] = (idx(i, j - 1), -1.0);
                m += 1;
            }
            if j + 1 < ny {
                v[m] = (idx(i, j + 1), -1.0);
                m += 1;
            }
            (v, m)
        };
        let mut off = Csr::default();
        off.rebuild(n, |k| neighbours(k).1, |k, o| o.copy_from_slice(&neighbours(k).0[..o.len()]));
        let diag = (0..n).map(|k| neighbours(k).1 as f64 + if k / nx == ny - 1 { 1.0 } else { 0.0 }).collect();
        PpeMatrix { diag, off: off.into() }
    }

    /// ‖b − A x‖ / ‖b‖, computed afresh.
    pub(crate) fn true_residual(a: &PpeMatrix, b: &[f64], x: &[f64]) -> f64 {
        let mut ax = vec![0.0; a.rows()];
        a.mul(x, &mut ax);
        let r: f64 = ax.iter().zip(b).map(|(p, q)| (p - q) * (p - q)).sum::<f64>().sqrt();
        r / b.iter().map(|v| v * v).sum::<f64>().sqrt()
    }

    /// b = A x for a known smooth x.
    pub(crate) fn rhs(a: &PpeMatrix) -> Vec<f64> {
        let x_true: Vec<f64> = (0..a.rows()).map(|i| (i as f64 * 0.37).sin() + 0.5).collect();
        let mut b = vec![0.0; a.rows()];
        a.mul(&x_true, &mut b);
        b
    }

    /// The n × n 1D Laplacian with Dirichlet ends: D⁻¹A = I − (shift)/2 has the eigenvalues
    /// 1 − cos(kπ/(n+1)), so ρ(D⁻¹A) = 1 + cos(π/(n+1)).
    fn laplacian_1d(n: usize) -> PpeMatrix {
        let mut off = Csr::default();
        let row = |i: usize| -> Vec<(u32, f64)> {
            let mut v = Vec::new();
            if i > 0 {
                v.push(((i - 1) as u32, -1.0));
            }
            if i + 1 < n {
                v.push(((i + 1) as u32, -1.0));
            }
            v
        };
        off.rebuild(n, |i| row(i).len(), |i, o| o.copy_from_slice(&row(i)));
        PpeMatrix { diag: vec![2.0; n], off: off.into() }
    }

    #[test]
    fn largest_tridiagonal_eigenvalue_is_found_by_bisection() {
        // tridiag(−1, 2, −1) of size m: λ_max = 2 + 2 cos(π/(m+1))
        for m in [1usize, 2, 7, 40] {
            let (alpha, beta) = (vec![2.0; m], vec![-1.0; m - 1]);
            let exact = 2.0 + 2.0 * (std::f64::consts::PI / (m + 1) as f64).cos();
            let got = largest_tridiagonal_eigenvalue(&alpha, &beta, 1.0);
            assert!((got - exact).abs() <= 1e-10 * exact, "m={m}: {got} against {exact}");
        }
    }

    /// The Lanczos estimate is a lower bound of ρ(D⁻¹A) (a Ritz value) and, after the
    /// default steps, close to it: on the 1D Laplacian, whose top eigenvalues crowd together
    /// (the hardest case for Lanczos and the power method alike), within 1 % at n = 1,000.
    #[test]
    fn spectral_radius_estimate_is_a_close_lower_bound() {
        let mut scratch = LanczosScratch::default();
        for n in [10usize, 1000] {
            let a = laplacian_1d(n);
            let exact = 1.0 + (std::f64::consts::PI / (n + 1) as f64).cos();
            let est = spectral_radius_estimate(&a, 2.0, LANCZOS_STEPS, &mut scratch);
            assert!(est <= exact * (1.0 + 1e-12), "n={n}: {est} above ρ = {exact}");
            assert!(est >= 0.99 * exact, "n={n}: {est} against ρ = {exact}");
            // capped by the bound it is given
            assert_eq!(spectral_radius_estimate(&a, 1.5, LANCZOS_STEPS, &mut scratch), 1.5);
        }
    }

    /// The damping set from the estimate keeps every level's Jacobi smoother convergent,
    /// ω ρ(D⁻¹A) < 2 with ρ taken to convergence (200 Lanczos steps): what makes the V-cycle
    /// symmetric positive definite. It sits near the 4/3 that ω = (2/3)·2/ρ̂ aims at.
    #[test]
    fn every_level_damping_keeps_the_smoother_convergent() {
        let mut scratch = LanczosScratch::default();
        for a in [random_ppe(80, 80, 3), poisson5(90, 90), laplacian_1d(2000)] {
            let mut amg = Amg::default();
            amg.setup(&a);
            assert!(amg.n_levels >= 3, "{:?}", amg.hierarchy());
            for l in 0..amg.n_levels - 1 {
                let m = if l == 0 { &a } else { &amg.mats[l - 1] };
                let mut sd = Vec::new();
                sqrt_diagonal(m, &mut sd);
                let g = gershgorin_scaled(m, &sd);
                let rho = spectral_radius_estimate(m, g, 200, &mut scratch);
                let w_rho = amg.levels[l].omega * rho;
                assert!(w_rho < 2.0 && w_rho > 1.2, "level {l} of {:?}: ω ρ = {w_rho}", amg.hierarchy());
            }
        }
    }

    /// The cycle reads the fine matrix's columns beside the f32 values rounded from the matrix
    /// it was loaded with: a matrix of the same rows but other entries is refused, not mixed.
    #[test]
    #[should_panic(expected = "the f32 values are of another matrix")]
    fn apply_refuses_a_matrix_other_than_the_one_loaded() {
        let a = random_ppe(30, 30, 5);
        let b = poisson5(30, 30); // 900 rows too, fewer entries
        let mut amg = Amg::default();
        amg.setup(&a);
        assert!(amg.has_coarse_levels());
        let r = vec![1.0; b.rows()];
        let mut z = vec![0.0; b.rows()];
        amg.apply(&b, &r, &mut z);
    }

    #[test]
    fn preconditioner_is_symmetric_and_positive() {
        for a in [random_ppe(40, 50, 7), poisson5(45, 45)] {
            let n = a.rows();
            let mut amg = Amg::default();
            amg.setup(&a);
            assert!(amg.hierarchy().len() >= 2, "{:?}", amg.hierarchy());
            let u: Vec<f64> = (0..n).map(|i| ((i * 7919) % 1013) as f64 / 1013.0 - 0.5).collect();
            let v: Vec<f64> = (0..n).map(|i| ((i * 104729) % 997) as f64 / 997.0 - 0.3).collect();
            let (mut mu, mut mv) = (vec![0.0; n], vec![0.0; n]);
            amg.apply(&a, &u, &mut mu);
            amg.apply(&a, &v, &mut mv);
            let uv: f64 = u.iter().zip(&mv).map(|(p, q)| p * q).sum();
            let vu: f64 = v.iter().zip(&mu).map(|(p, q)| p * q).sum();
            let scale = (u.iter().zip(&mu).map(|(p, q)| p * q).sum::<f64>()
                * v.iter().zip(&mv).map(|(p, q)| p * q).sum::<f64>())
            .sqrt();
            assert!((uv - vu).abs() <= 1e-10 * scale, "u·Mv = {uv}, v·Mu = {vu}");
            assert!(u.iter().zip(&mu).map(|(p, q)| p * q).sum::<f64>() > 0.0);
        }
    }

    #[test]
    fn results_do_not_depend_on_thread_count() {
        let a = random_ppe(60, 50, 11);
        let b = rhs(&a);
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| {
                let mut s = AmgPcg::default();
                let mut x = vec![0.0; a.rows()];
                let st = s.solve(&a, &b, &mut x, 1e-10, 100);
                // a second setup on warmed buffers gives the same result
                let mut x2 = vec![0.0; a.rows()];
                let st2 = s.solve(&a, &b, &mut x2, 1e-10, 100);
                assert_eq!(st, st2);
                assert_eq!(x, x2);
                (st, x)
            })
        };
        let (s1, x1) = run(1);
        let (s3, x3) = run(3);
        assert_eq!(s1, s3);
        assert!(x1.iter().zip(&x3).all(|(p, q)| p.to_bits() == q.to_bits()));
    }

    #[test]
    fn a_kept_hierarchy_still_solves_a_changed_matrix_to_tolerance() {
        // the next step's matrix: the same pattern, A1 = S A0 S with S = diag(1 + 2 % sin(0.7 i))
        // (symmetric, positive definite, every coefficient changed by up to 4 %)
        let a0 = poisson5(60, 60);
        let mut a1 = a0.clone();
        let scale: Vec<f64> = (0..a0.rows()).map(|i| 1.0 + 0.02 * (i as f64 * 0.7).sin()).collect();
        for i in 0..a1.rows() {
            a1.diag[i] *= scale[i] * scale[i];
        }
        for i in 0..a1.rows() {
            let (lo, hi) = (a1.off.offsets()[i], a1.off.offsets()[i + 1]);
            for k in lo..hi {
                a1.off.vals[k] *= scale[i] * scale[a1.off.cols()[k] as usize];
            }
        }
        let b = rhs(&a1);
        let mut pcg = AmgPcg::new(AmgParams::default());
        let mut x = vec![0.0; a0.rows()];
        pcg.solve_reusing(&a0, &rhs(&a0), &mut x, 1e-10, 500, FineRows::Same, 10);
        let fresh_iterations = pcg.iterations_at_setup;
        let mut x = vec![0.0; a1.rows()];
        let kept = pcg.solve_reusing(&a1, &b, &mut x, 1e-10, 500, FineRows::Same, 10);
        assert_eq!(pcg.since_setup, 2, "the hierarchy was rebuilt");
        assert!(kept.converged && true_residual(&a1, &b, &x) <= 1.01e-10);
        // the reuse rule's own bound: within 1.25 × (+2) of a fresh hierarchy's iterations
        assert!(4 * kept.iterations <= 5 * fresh_iterations + 8, "{} against {}", kept.iterations, fresh_iterations);
        // different rows (or max_reuse reached) rebuild it
        pcg.solve_reusing(&a1, &b, &mut x, 1e-10, 500, FineRows::New, 10);
        assert_eq!(pcg.since_setup, 1);
        pcg.solve_reusing(&a1, &b, &mut x, 1e-10, 500, FineRows::Same, 1);
        assert_eq!(pcg.since_setup, 1);
    }

    /// `a` without the rows and columns where `drop` is true: the dropped unknowns become
    /// p = 0 (Dirichlet), their weight left on their neighbours' diagonals. Returns the matrix
    /// and the old row of each new row.
    fn drop_rows(a: &PpeMatrix, drop: impl Fn(usize) -> bool) -> (PpeMatrix, Vec<u32>) {
        let mut new_of_old = vec![UNAGG; a.rows()];
        let mut old_of_new = Vec::new();
        for i in 0..a.rows() {
            if !drop(i) {
                new_of_old[i] = old_of_new.len() as u32;
                old_of_new.push(i as u32);
            }
        }
        let kept = |i: usize| a.off.entries(i).filter(|&(j, _)| new_of_old[j as usize] != UNAGG);
        let mut off = Csr::default();
        off.rebuild(
            old_of_new.len(),
            |r| kept(old_of_new[r] as usize).count(),
            |r, out| {
                for (o, (j, v)) in out.iter_mut().zip(kept(old_of_new[r] as usize)) {
                    *o = (new_of_old[j as usize], v);
                }
            },
        );
        let diag = old_of_new.iter().map(|&i| a.diag[i as usize]).collect();
        (PpeMatrix { diag, off: off.into() }, old_of_new)
    }

    #[test]
    fn a_hierarchy_remapped_to_other_unknowns_still_solves_to_tolerance() {
        // a free surface that moved: the unknowns of a ragged top band (p = 0 above it) shift
        // by one column, so that some rows leave the system and others join it
        let (nx, ny) = (60, 60);
        let full = poisson5(nx, ny);
        let surface = |shift: usize| move |i: usize| i / nx >= ny - 1 - (i % nx + shift) % 3;
        let (a0, rows0) = drop_rows(&full, surface(0));
        let (a1, rows1) = drop_rows(&full, surface(1));
        let mut row0_of = vec![UNAGG; full.rows()];
        for (r, &i) in rows0.iter().enumerate() {
            row0_of[i as usize] = r as u32;
        }
        let old_of_new: Vec<u32> = rows1.iter().map(|&i| row0_of[i as usize]).collect();
        assert!(old_of_new.iter().any(|&o| o == UNAGG), "the test needs rows new to the system");
        let mut pcg = AmgPcg::new(AmgParams::default());
        let mut x = vec![0.0; a0.rows()];
        pcg.solve_reusing(&a0, &rhs(&a0), &mut x, 1e-10, 500, FineRows::New, 10);
        let b = rhs(&a1);
        let mut x = vec![0.0; a1.rows()];
        let kept = pcg.solve_reusing(&a1, &b, &mut x, 1e-10, 500, FineRows::Remapped(&old_of_new), 10);
        assert_eq!(pcg.since_setup, 2, "the hierarchy was rebuilt");
        assert!(kept.converged && true_residual(&a1, &b, &x) <= 1.01e-10, "{kept:?}");
        let mut fresh = AmgPcg::new(AmgParams::default());
        let mut y = vec![0.0; a1.rows()];
        let f = fresh.solve(&a1, &b, &mut y, 1e-10, 500);
        assert!(4 * kept.iterations <= 5 * f.iterations + 8, "{} against {}", kept.iterations, f.iterations);
        // the same pressure as a fresh hierarchy's, to the tolerance
        let err = x.iter().zip(&y).map(|(p, q)| (p - q).abs()).fold(0.0, f64::max);
        let scale = y.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(err <= 1e-7 * scale, "{err} against {scale}");
    }

    #[test]
    fn small_system_is_solved_by_the_coarsest_level_alone() {
        let a = poisson5(10, 10);
        let b = rhs(&a);
        let mut s = AmgPcg::default();
        let mut x = vec![0.0; a.rows()];
        let st = s.solve(&a, &b, &mut x, 1e-10, 10);
        assert_eq!(s.amg.hierarchy().len(), 1);
        assert!(st.converged && st.iterations <= 2, "{st:?}");
        assert!(true_residual(&a, &b, &x) < 1e-9);
    }

    /// Iterations stay roughly flat with N; timings vs Jacobi-PCG (run with --release
    /// --nocapture to read the table).
    #[test]
    fn iterations_stay_flat_with_size() {
        let mut sides = vec![32usize, 100];
        if !cfg!(debug_assertions) {
            sides.push(316);
        }
        println!(
            "{:>8} {:>7} {:>6} {:>5} {:>9} {:>9} {:>6} {:>10} {:>5}",
            "matrix", "n", "levels", "opc", "setup ms", "solve ms", "iters", "jacobi ms", "iters"
        );
        for kind in ["mps", "5pt"] {
            for &s in &sides {
                let a = if kind == "mps" { random_ppe(s, s, 3) } else { poisson5(s, s) };
                let n = a.rows();
                let b = rhs(&a);
                let mut amg = AmgPcg::default();
                amg.amg.setup(&a); // warm the buffers
                let t = Instant::now();
                amg.amg.setup(&a);
                let setup = t.elapsed().as_secs_f64() * 1e3;
                let mut x = vec![0.0; n];
                let t = Instant::now();
                let st = amg.cg.solve(&a, &b, &mut x, 1e-8, 200, &mut amg.amg); // the setup above
                let solve = t.elapsed().as_secs_f64() * 1e3;
                let res = true_residual(&a, &b, &x);
                let mut xj = vec![0.0; n];
                let mut pcg = Pcg::default();
                let t = Instant::now();
                let sj = pcg.solve(&a, &b, &mut xj, 1e-8, 20_000);
                let tj = t.elapsed().as_secs_f64() * 1e3;
                println!(
                    "{kind:>8} {n:>7} {:>6} {:>5.2} {setup:>9.2} {solve:>9.2} {:>6} {tj:>10.2} {:>5}",
                    amg.amg.hierarchy().len(),
                    amg.amg.operator_complexity(),
                    st.iterations,
                    sj.iterations
                );
                assert!(st.converged, "{kind} n={n}: {st:?}");
                assert!(res <= 1.5e-8, "{kind} n={n}: true residual {res}");
                assert!(st.iterations <= 40, "{kind} n={n}: {st:?}");
                // with ω from the Lanczos estimate of ρ(D⁻¹A) (measured 12–14; 16–18 with the
                // Gershgorin bound it replaced)
                assert!(kind != "mps" || st.iterations <= 15, "{kind} n={n}: {st:?}");
                assert!(sj.converged && sj.iterations > st.iterations, "{kind} n={n}: {sj:?}");
            }
        }
    }

    /// The 3D MPS Laplacian (re = 2.1 l0, w = re/r − 1) of a 20³ lattice, Neumann on five faces,
    /// Dirichlet above the top: with the 3D strength threshold the hierarchy has a coarse space
    /// in the interior and AMG-PCG reaches 1e-8 in at most 20 iterations (14 measured; with the
    /// 2D threshold θ = 0.08 the nearest neighbours are not strong and it takes 44).
    #[test]
    fn three_d_lattice_laplacian_converges_fast_with_the_3d_threshold() {
        let a = PpeMatrix::lattice_laplacian_3d(20, 2.1);
        let nn = a.rows();
        let b = rhs(&a);
        let mut x = vec![0.0; nn];
        let stats = AmgPcg::new(AmgParams::for_dimension(3)).solve(&a, &b, &mut x, 1e-8, 500);
        assert!(stats.converged && stats.iterations <= 20, "{stats:?}");
        assert!(true_residual(&a, &b, &x) <= 1.5e-8);
    }
}
