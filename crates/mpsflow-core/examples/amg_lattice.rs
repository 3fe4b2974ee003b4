//! AMG-PCG against Jacobi-PCG on the 3D MPS Laplacian (re = 2.1 l0, weights re/r − 1) of an
//! n³ lattice, Neumann on five faces and Dirichlet (p = 0) just above the top:
//!
//!     cargo run --release -p mpsflow-core --example amg_lattice -- [n] [strength]
//!
//! Prints the iterations to 1e-8 from zero, the wall time (AMG: setup included) and the
//! hierarchy. `strength` defaults to the 3D default of `AmgParams::for_dimension`.

use mpsflow_core::ppe::amg::AmgParams;
use mpsflow_core::ppe::{AmgPcg, Pcg, PpeMatrix};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args.get(1).map(|s| s.parse().unwrap()).unwrap_or(30);
    let theta: f64 = args.get(2).map(|s| s.parse().unwrap()).unwrap_or(AmgParams::for_dimension(3).strength);
    let a = PpeMatrix::lattice_laplacian_3d(n, 2.1);
    let x: Vec<f64> = (0..a.rows()).map(|i| ((i as f64) * 0.37).sin()).collect();
    let mut b = vec![0.0; a.rows()];
    a.mul(&x, &mut b);
    let p = AmgParams { strength: theta, ..AmgParams::for_dimension(3) };
    let mut s = AmgPcg::new(p);
    let mut sol = vec![0.0; a.rows()];
    let t = std::time::Instant::now();
    let st = s.solve(&a, &b, &mut sol, 1e-8, 2000);
    println!("n={} rows={} theta={} AMG {:?} {:.3}s hierarchy {:?} complexity {:.2}", n, a.rows(), theta, st.iterations, t.elapsed().as_secs_f64(), s.amg.hierarchy(), s.amg.operator_complexity());
    let mut sol = vec![0.0; a.rows()];
    let t = std::time::Instant::now();
    let st = Pcg::default().solve(&a, &b, &mut sol, 1e-8, 5000);
    println!("  Jacobi {:?} {:.3}s", st.iterations, t.elapsed().as_secs_f64());
}
