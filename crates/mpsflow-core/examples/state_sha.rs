//! Bit-identity harness of the engine: runs the reference cases 60 steps with 1 and with 2
//! rayon threads and prints one FNV-1a hash per run over the bytes of the final positions,
//! velocities and pressures in input order:
//!
//!     cargo run --release -p mpsflow-core --example state_sha [filter]
//!
//! and compare with the table of the code before the change (stdout only: the run times go to
//! stderr), e.g. `... --example state_sha | diff crates/mpsflow-core/examples/state_sha.txt -`.
//! state_sha.txt is the table of the current engine (x86-64 Linux, the workspace's
//! toolchain); a change that alters results on purpose replaces it in the same commit.
//!
//! A refactor of the engine that claims to change no result must print the same table before
//! and after. The cases are coarse versions of cases/dam_break_2d.toml, dam_break_3d.toml and
//! sloshing_sway_2d.toml (the sway without its ramp, so that the walls accelerate from the
//! first step), with the defaults of python/mpsflow/parameters.py, mapped onto the engine's
//! parameters as the binding maps the dict the front end sends; the variants change one scheme
//! choice each, so that every branch of the step is covered. `filter` runs only the cases
//! whose name contains it.
//!
//! To measure how far a change that alters the last bits moves the state, write the final
//! states (1 thread) of the code before it with `--dump DIR` and run the code after it with
//! `--compare DIR`: each line then ends in the largest position difference in units of l0
//! (and the largest velocity and pressure differences relative to the largest speed and
//! pressure of the run).

#[path = "cases/mod.rs"]
mod cases;

use cases::{defaults, tank, Flat, Operators};
use mpsflow_core::{
    Engine, GradientModel, KernelShape, Kind, LinearSolver, Particles, Profile, RigidMotion, SourceTerm,
    SurfaceDetection, WallPressure,
};

const STEPS: usize = 60;

/// FNV-1a (64 bit) over the bytes of positions, velocities and pressures in input order.
fn state_hash<const D: usize>(e: &Engine<D>) -> u64 {
    let p = &e.particles;
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |v: f64| {
        for b in v.to_le_bytes() {
            h ^= b as u64;
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
    };
    // the engine's order is by cell; input order is by id
    let mut by_id = vec![0; p.len()];
    for (i, &id) in p.id.iter().enumerate() {
        by_id[id as usize] = i;
    }
    for field in [&p.position, &p.velocity] {
        by_id.iter().for_each(|&i| field[i].iter().for_each(|&c| eat(c)));
    }
    by_id.iter().for_each(|&i| eat(p.pressure[i]));
    h
}

/// The final state in input order (by id): positions, velocities, pressures.
struct State {
    values: Vec<f64>,
}

impl State {
    fn of<const D: usize>(e: &Engine<D>) -> Self {
        let p = &e.particles;
        let mut by_id = vec![0; p.len()];
        for (i, &id) in p.id.iter().enumerate() {
            by_id[id as usize] = i;
        }
        let mut values = Vec::with_capacity(p.len() * (2 * D + 1));
        for field in [&p.position, &p.velocity] {
            by_id.iter().for_each(|&i| values.extend_from_slice(&field[i]));
        }
        values.extend(by_id.iter().map(|&i| p.pressure[i]));
        State { values }
    }

    fn file(dir: &std::path::Path, name: &str) -> std::path::PathBuf {
        dir.join(format!("{}.f64", name.replace([' ', '=', '+'], "_")))
    }

    fn write(&self, path: &std::path::Path) {
        let bytes: Vec<u8> = self.values.iter().flat_map(|v| v.to_le_bytes()).collect();
        std::fs::write(path, bytes).expect("write the state");
    }

    fn read(path: &std::path::Path) -> Self {
        let bytes = std::fs::read(path).expect("read the state");
        let values = bytes.chunks_exact(8).map(|b| f64::from_le_bytes(b.try_into().unwrap())).collect();
        State { values }
    }

    /// Largest |Δx|/l0, |Δv|/max|v| and |Δp|/max|p| between two states of `n` particles.
    fn difference<const D: usize>(&self, other: &State, l0: f64) -> (f64, f64, f64) {
        let n = self.values.len() / (2 * D + 1);
        if other.values.len() != self.values.len() {
            return (f64::NAN, f64::NAN, f64::NAN);
        }
        let (a, b) = (&self.values, &other.values);
        let largest = |from: usize, len: usize, scale: f64| {
            (from..from + len).map(|k| (a[k] - b[k]).abs()).fold(0.0, f64::max) / scale
        };
        let v_max = (0..n).map(|i| (0..D).map(|c| a[n * D + i * D + c].powi(2)).sum::<f64>().sqrt()).fold(0.0, f64::max);
        let p_max = a[2 * n * D..].iter().map(|p| p.abs()).fold(0.0, f64::max);
        let dv = (0..n)
            .map(|i| (0..D).map(|c| (a[n * D + i * D + c] - b[n * D + i * D + c]).powi(2)).sum::<f64>().sqrt())
            .fold(0.0, f64::max);
        let dx = (0..n).map(|i| (0..D).map(|c| (a[i * D + c] - b[i * D + c]).powi(2)).sum::<f64>().sqrt()).fold(0.0, f64::max);
        (dx / l0, dv / v_max, largest(2 * n * D, n, p_max))
    }
}

/// What `--dump DIR` or `--compare DIR` asked for.
enum Keep {
    Nothing,
    Dump(std::path::PathBuf),
    Compare(std::path::PathBuf),
}

struct Run<const D: usize> {
    name: String,
    params: Flat<D>,
    particles: Particles<D>,
}

/// The hash after the run, its time, the particles removed and the error that stopped it
/// early, if one did (a scheme that blows up on this coarse case is hashed where it stopped).
fn run<const D: usize>(case: &Run<D>, threads: usize) -> (u64, f64, u64, String, State) {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("thread pool");
    pool.install(|| {
        let mut e = Engine::new(case.params.engine(), case.particles.clone()).expect("valid case");
        let mut reports = Vec::new();
        let stopped = match e.advance(f64::INFINITY, STEPS, &mut reports) {
            Ok(()) => String::new(),
            Err(err) => format!(", stopped: {err}"),
        };
        (state_hash(&e), e.time, e.removed, stopped, State::of(&e))
    })
}

fn report<const D: usize>(cases: &[Run<D>], filter: &str, keep: &Keep) {
    for c in cases.iter().filter(|c| c.name.contains(filter)) {
        let t = std::time::Instant::now();
        let (h1, time, removed, stopped, state) = run(c, 1);
        let (h2, _, _, _, _) = run(c, 2);
        let same = if h1 == h2 { "" } else { "  THREAD COUNTS DIFFER" };
        let diff = match keep {
            Keep::Nothing => String::new(),
            Keep::Dump(dir) => {
                state.write(&State::file(dir, &c.name));
                String::new()
            }
            Keep::Compare(dir) => {
                let (dx, dv, dp) = state.difference::<D>(&State::read(&State::file(dir, &c.name)), c.params.l0);
                format!("; max |dx| = {dx:.2e} l0, |dv| = {dv:.2e} max|v|, |dp| = {dp:.2e} max|p|")
            }
        };
        println!("{:<28} {h1:016x} {h2:016x}  t = {time:.6} s, removed {removed}{same}{stopped}{diff}", c.name);
        eprintln!("{}: {:.1} s", c.name, t.elapsed().as_secs_f64());
    }
}

/// The 2D dam break (column a wide, 2a high, tank 4a × 3a, a = 0.146 m) at l0 = a/16, with
/// each variant's change applied to the defaults.
fn dam_break_2d() -> Vec<Run<2>> {
    let l0 = 0.146 / 16.0;
    let (cells, fluid) = ([64, 48], [16, 32]);
    let base = defaults::<2>(l0, cells, 32.0 * l0);
    let particles = tank::<2>(l0, cells, fluid, base.max_radius());
    type Change = fn(&mut Flat<2>);
    let variants: Vec<(&str, Change)> = vec![
        ("default", |_| {}),
        ("source=hattori", |p| p.source = SourceTerm::Hattori),
        ("operators=ko96", |p| p.operators = Operators::Ko96),
        ("source=standard", |p| p.source = SourceTerm::Standard { relaxation: 0.9 }),
        ("source=hs", |p| p.source = SourceTerm::HigherOrder),
        ("source=ecs", |p| p.source = SourceTerm::ErrorCompensating),
        ("source=blend", |p| p.source = SourceTerm::Blend { gamma: 0.05 }),
        ("ko96+hattori", |p| {
            p.operators = Operators::Ko96;
            p.source = SourceTerm::Hattori;
        }),
        ("ko96+ecs", |p| {
            p.operators = Operators::Ko96;
            p.source = SourceTerm::ErrorCompensating;
        }),
        ("ko96+hs+uncalibrated", |p| {
            p.operators = Operators::Ko96;
            p.source = SourceTerm::HigherOrder;
            p.calibrate_density = false;
        }),
        ("ko96+corrected", |p| {
            p.operators = Operators::Ko96;
            p.gradient = GradientModel::Corrected;
        }),
        ("ko96+short-repulsion", |p| {
            p.operators = Operators::Ko96;
            p.gradient = GradientModel::ShortRepulsion;
        }),
        ("ko96+density-adjoint", |p| {
            p.operators = Operators::Ko96;
            p.gradient = GradientModel::DensityAdjoint;
        }),
        ("ko96+dirichlet+classic", |p| {
            p.operators = Operators::Ko96;
            p.ghost_air = false;
            p.wall = WallPressure::Classic;
            p.ignore_surface_deficit = false;
        }),
        ("wall=classic", |p| p.wall = WallPressure::Classic),
        ("clamp=off", |p| p.clamp_negative = false),
        ("dry_walls=off", |p| p.dry_walls = false),
        ("ghost_air=off", |p| p.ghost_air = false),
        ("air_weight=1", |p| p.air_weight = 1.0),
        ("ignore_deficit=off", |p| p.ignore_surface_deficit = false),
        ("corrections=off", |p| {
            p.variational_correction = false;
            p.divergence_correction = false;
        }),
        ("kernel=quadratic", |p| {
            p.variational_kernel = KernelShape::Quadratic;
            p.re_variational = 1.5 * p.l0;
        }),
        ("kernel=wendland-c4", |p| {
            p.variational_kernel = KernelShape::WendlandC4;
            p.re_variational = 2.5 * p.l0;
        }),
        ("surface=density+count", |p| p.surface = SurfaceDetection::DensityAndCount { beta_count: 0.85 }),
        ("surface=distribution", |p| p.surface = SurfaceDetection::Distribution { asymmetry: 0.1, beta_low: 0.8 }),
        ("compressibility", |p| p.compressibility = 1e-7),
        ("collision=off", |p| p.collision = None),
        ("solver=pcg-jacobi", |p| p.solver = LinearSolver::Jacobi),
        ("solver=pcg-amg", |p| p.solver = LinearSolver::Amg),
        ("fixed-dt", |p| p.courant = 0.0),
    ];
    let mut runs: Vec<Run<2>> = variants
        .into_iter()
        .map(|(name, change)| {
            let mut params = base.clone();
            change(&mut params);
            Run { name: format!("dam2d {name}"), params, particles: particles.clone() }
        })
        .collect();
    // The column spun at 20 rad/s (up to 3.3 m/s) with a jitter of 0.2 m/s: particles
    // collide, the adaptive Δt acts and the neighbour lists are rebuilt within the reuse window.
    let mut stirred = particles.clone();
    let centre = [8.0 * l0, 16.0 * l0];
    for (i, ((v, x), k)) in stirred.velocity.iter_mut().zip(&stirred.position).zip(&stirred.kind).enumerate() {
        if *k == Kind::Fluid {
            let jitter = 0.2 * ((i as f64) * 0.7).sin();
            *v = [-20.0 * (x[1] - centre[1]) + jitter, 20.0 * (x[0] - centre[0]) - jitter];
        }
    }
    let mut no_collision = base.clone();
    no_collision.collision = None;
    runs.push(Run { name: "dam2d stirred".into(), params: base.clone(), particles: stirred.clone() });
    runs.push(Run { name: "dam2d stirred collision=off".into(), params: no_collision, particles: stirred });
    runs
}

/// The 3D dam break (the 2D column extruded a deep) at l0 = a/8.
fn dam_break_3d() -> Vec<Run<3>> {
    let l0 = 0.146 / 8.0;
    let (cells, fluid) = ([32, 8, 24], [8, 8, 16]);
    let base = defaults::<3>(l0, cells, 16.0 * l0);
    let particles = tank::<3>(l0, cells, fluid, base.max_radius());
    let mut ko96 = base.clone();
    ko96.operators = Operators::Ko96;
    vec![
        Run { name: "dam3d default".into(), params: base, particles: particles.clone() },
        Run { name: "dam3d operators=ko96".into(), params: ko96, particles },
    ]
}

/// Sway sloshing (tank 1.73 m long, water 0.6 m deep, sway 0.032 m at 1.3 s, rv = 3 l0 as in
/// the case file) at l0 = 0.02 m: about 2,600 unknowns, so that `auto` solves by AMG.
fn sway_2d() -> Vec<Run<2>> {
    let l0 = 0.02;
    let (cells, fluid) = ([86, 50], [86, 30]);
    let mut base = defaults::<2>(l0, cells, 30.0 * l0);
    base.re_variational = 3.0 * l0;
    let amplitude = 0.032;
    let omega = 2.0 * std::f64::consts::PI / 1.3;
    // case.py: the oscillating walls' speed enters u_est, hence dt_max and max_speed
    let u_est = (2.0 * 9.81 * 30.0 * l0).sqrt() + amplitude * omega;
    base.dt_max = 0.2 * l0 / u_est;
    base.max_speed = 20.0 * u_est;
    base.motions = vec![RigidMotion {
        group: 0,
        translation: [Profile::Sinusoid { amplitude, period: 1.3, phase: 0.0, ramp: 0.0 }, Profile::Zero],
        rotation: Profile::Zero,
        axis: [0.0, 0.0, 1.0],
        pivot: [0.865, 0.0],
    }];
    let particles = tank::<2>(l0, cells, fluid, base.max_radius());
    let mut ko96 = base.clone();
    ko96.operators = Operators::Ko96;
    let mut hattori = base.clone();
    hattori.source = SourceTerm::Hattori;
    vec![
        Run { name: "sway2d default".into(), params: base, particles: particles.clone() },
        Run { name: "sway2d source=hattori".into(), params: hattori, particles: particles.clone() },
        Run { name: "sway2d operators=ko96".into(), params: ko96, particles },
    ]
}

fn main() {
    let mut filter = String::new();
    let mut keep = Keep::Nothing;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--dump" | "--compare" => {
                let dir = std::path::PathBuf::from(args.next().expect("a folder after --dump or --compare"));
                if a == "--dump" {
                    std::fs::create_dir_all(&dir).expect("make the dump folder");
                    keep = Keep::Dump(dir);
                } else {
                    keep = Keep::Compare(dir);
                }
            }
            _ => filter = a,
        }
    }
    println!("{:<28} {:<16} {:<16}", "case (60 steps)", "1 thread", "2 threads");
    report(&dam_break_2d(), &filter, &keep);
    report(&dam_break_3d(), &filter, &keep);
    report(&sway_2d(), &filter, &keep);
}
