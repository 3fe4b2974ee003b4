//! Micro-benchmarks: neighbour search, the PPE matrix–vector product, the AMG setup and
//! cycle, the fixed cost of a parallel loop, and a STREAM-like copy on the same machine, so that the product's memory traffic can be read as a fraction of what
//! the machine moves.
//!
//!     cargo bench -p mpsflow-core --bench kernels
//!
//! The matrix is an MPS Laplacian pattern (re = 3.1 l0, weights re/r − 1) on a square lattice
//! of the 2D dam break's size, with a Dirichlet top row (the V-cycle also on a 40³ lattice of
//! the 3D Laplacian, re = 2.1 l0); the product is also timed on a
//! 1,800 × 1,800 lattice (3.24 M rows, 1.1 GB of entries: larger than the caches, whose last
//! level this machine reports as 480 MiB) beside a copy of 1 GiB with one and with two threads.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use mpsflow_core::csr::Csr;
use mpsflow_core::kernel::weight;
use mpsflow_core::neighbours::NeighbourList;
use mpsflow_core::ppe::amg::{Amg, AmgParams, FineRows};
use mpsflow_core::ppe::{AmgPcg, PpeMatrix};
use rayon::prelude::*;
use std::hint::black_box;

const NX: usize = 73;
const NY: usize = 146;

/// Rows of the large system's lattice side (3.24 M unknowns).
const NX_LARGE: usize = 1800;

fn lattice() -> Vec<[f64; 2]> {
    (0..NX * NY).map(|k| [(k % NX) as f64 + 0.5, (k / NX) as f64 + 0.5]).collect()
}

fn mps_matrix(nx: usize, ny: usize) -> PpeMatrix {
    let re = 3.1;
    let reach = 3i64;
    let n = nx * ny;
    let row_of = |k: usize, out: Option<&mut [(u32, f64)]>| -> usize {
        let (i, j) = ((k % nx) as i64, (k / nx) as i64);
        let mut m = 0;
        let mut out = out;
        for dj in -reach..=reach {
            for di in -reach..=reach {
                let (ii, jj) = (i + di, j + dj);
                let w = weight(((di * di + dj * dj) as f64).sqrt(), re);
                if w > 0.0 && (0..nx as i64).contains(&ii) && (0..ny as i64).contains(&jj) {
                    if let Some(o) = out.as_deref_mut() {
                        o[m] = ((jj as usize * nx + ii as usize) as u32, -w);
                    }
                    m += 1;
                }
            }
        }
        m
    };
    let mut off = Csr::default();
    off.rebuild(n, |k| row_of(k, None), |k, out| {
        row_of(k, Some(out));
    });
    let diag = (0..n)
        .map(|k| -off.row(k).iter().map(|e| e.1).sum::<f64>() + if k / nx == ny - 1 { 1.0 } else { 0.0 })
        .collect();
    PpeMatrix { diag, off: off.into() }
}

/// Bytes a product y = A x moves at least: values and columns once (12 B per entry, as
/// stored), x, y and the diagonal.
fn matvec_bytes(a: &PpeMatrix) -> u64 {
    (a.off.nnz() * 12 + a.rows() * 8 * 3) as u64
}

fn benches(c: &mut Criterion) {
    let x = lattice();
    let mut nl = NeighbourList::<2>::new([0.0, 0.0], [NX as f64, NY as f64], 3.6);
    let mut g = c.benchmark_group("neighbour_search");
    g.throughput(Throughput::Elements(x.len() as u64));
    g.bench_function("build_2d_10k_radius_3.6l0", |b| b.iter(|| nl.build(black_box(&x))));
    g.finish();

    let a = mps_matrix(NX, NY);
    let nnz = a.off.nnz() + a.rows();
    let v: Vec<f64> = (0..a.rows()).map(|i| (i as f64 * 0.1).sin()).collect();
    let mut y = vec![0.0; a.rows()];
    let mut g = c.benchmark_group("ppe_matvec");
    g.throughput(Throughput::Bytes(matvec_bytes(&a)));
    g.bench_function(format!("2d_10k_rows_{nnz}_nonzeros"), |b| b.iter(|| a.mul(black_box(&v), &mut y)));
    g.finish();
    {
        let big = mps_matrix(NX_LARGE, NX_LARGE);
        let nnz = big.off.nnz() + big.rows();
        let v: Vec<f64> = (0..big.rows()).map(|i| (i as f64 * 0.1).sin()).collect();
        let mut y = vec![0.0; big.rows()];
        let mut g = c.benchmark_group("ppe_matvec_large");
        g.sample_size(10);
        g.throughput(Throughput::Bytes(matvec_bytes(&big)));
        g.bench_function(format!("2d_3M_rows_{nnz}_nonzeros"), |b| b.iter(|| big.mul(black_box(&v), &mut y)));
        g.finish();
    }

    // the AMG preconditioner on the same system: setup, one V-cycle, and a whole AMG-PCG
    // solve to 1e-8 from zero (the right-hand side of a smooth field)
    let mut amg = Amg::new(AmgParams::default());
    let mut z = vec![0.0; a.rows()];
    let mut g = c.benchmark_group("amg");
    g.bench_function("setup_2d_10k", |b| b.iter(|| amg.setup(black_box(&a))));
    amg.setup(&a);
    g.bench_function("vcycle_2d_10k", |b| b.iter(|| amg.apply(&a, black_box(&v), &mut z)));
    let mut rhs = vec![0.0; a.rows()];
    a.mul(&v, &mut rhs);
    let mut solver = AmgPcg::new(AmgParams::default());
    let mut sol = vec![0.0; a.rows()];
    let stats = solver.solve(&a, &rhs, &mut sol, 1e-8, 500);
    eprintln!("AMG-PCG from zero to 1e-8: {stats:?}");
    g.bench_function("pcg_solve_2d_10k_kept_hierarchy", |b| {
        b.iter(|| {
            sol.iter_mut().for_each(|s| *s = 0.0);
            solver.solve_reusing(&a, black_box(&rhs), &mut sol, 1e-8, 500, FineRows::Same, usize::MAX)
        })
    });
    // one V-cycle on the 3D dam break's scale (40³ = 64,000 unknowns, as its ~60k case), whose
    // prolongator rows are short
    let a3 = PpeMatrix::lattice_laplacian_3d(40, 2.1);
    let v3: Vec<f64> = (0..a3.rows()).map(|i| ((i as f64) * 0.37).sin()).collect();
    let mut z3 = vec![0.0; a3.rows()];
    let mut amg3 = Amg::new(AmgParams::for_dimension(3));
    amg3.setup(&a3);
    g.bench_function("vcycle_3d_64k", |b| b.iter(|| amg3.apply(&a3, black_box(&v3), &mut z3)));
    g.finish();
    eprintln!("AMG hierarchy (rows, nonzeros): {:?}", amg.hierarchy());
    eprintln!("3D AMG hierarchy (rows, nonzeros): {:?}", amg3.hierarchy());

    // the fixed cost of one parallel loop inside the pool, as the engine runs it (`advance`
    // works on a pool thread): a trivial update of the 2D dam break's 13,610 values, the
    // loop's work alone serially beside it
    let mut vals = vec![0.0f64; 13_610];
    let mut g = c.benchmark_group("parallel_loop");
    g.bench_function("in_pool_13610_values", |b| {
        b.iter_custom(|iters| {
            rayon::scope(|_| {
                let t = std::time::Instant::now();
                for _ in 0..iters {
                    black_box(&mut vals).par_iter_mut().with_min_len(256).for_each(|x| *x += 1.0);
                }
                t.elapsed()
            })
        })
    });
    g.bench_function("serial_13610_values", |b| {
        b.iter(|| black_box(&mut vals).iter_mut().for_each(|x| *x += 1.0))
    });
    g.finish();

    // STREAM-like copy of 32 MiB (larger than the caches): bytes read + written
    let src = vec![1.0f64; 4 << 20];
    let mut dst = vec![0.0f64; 4 << 20];
    let mut g = c.benchmark_group("stream");
    g.throughput(Throughput::Bytes((src.len() * 16) as u64));
    g.bench_function("copy_32MiB", |b| b.iter(|| dst.copy_from_slice(black_box(&src))));
    g.finish();
    // and of 1 GiB, beyond the last-level cache, with one thread and with the pool's threads
    // (the product above runs on the pool)
    let src = vec![1.0f64; 128 << 20];
    let mut dst = vec![0.0f64; 128 << 20];
    let mut g = c.benchmark_group("stream_large");
    g.sample_size(10);
    g.throughput(Throughput::Bytes((src.len() * 16) as u64));
    g.bench_function("copy_1GiB_1_thread", |b| b.iter(|| dst.copy_from_slice(black_box(&src))));
    g.bench_function("copy_1GiB_pool", |b| {
        b.iter(|| {
            dst.par_chunks_mut(1 << 16).zip(black_box(&src).par_chunks(1 << 16)).for_each(|(d, s)| d.copy_from_slice(s))
        })
    });
    g.finish();
}

criterion_group! {
    name = kernels;
    config = Criterion::default().sample_size(20);
    targets = benches
}
criterion_main!(kernels);
