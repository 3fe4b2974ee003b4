//! The reference cases' particles and parameters, shared by the examples (`#[path]`-included):
//! an open box tank with its wall and dummy layers, and the flat parameters the front end
//! sends for a case with every default of python/mpsflow/parameters.py.

use mpsflow_core::particles::NO_GROUP;
use mpsflow_core::{
    CollisionModel, Discretisation, EscapePolicy, FreeSurface, GradientModel, KernelShape, Kind, Ko96Options,
    LinearSolver, Parameters, ParticleShifting, Particles, PressureFloor, RigidMotion, SourceTerm, SurfaceDetection,
    VariationalOptions, WallPressure,
};

/// An open box tank of `cells` lattice cells, filled with water over `fluid_cells` from its
/// low corner, with one wall layer and floor(re_max/l0) dummy layers outside it; every wall
/// and dummy particle in group 0 (the tank's).
pub fn tank<const D: usize>(l0: f64, cells: [i64; D], fluid_cells: [i64; D], re_max: f64) -> Particles<D> {
    let layers = (re_max / l0 + 1e-9).floor() as i64 + 1;
    let mut p = Particles::<D>::default();
    let lo = [-layers; D];
    let mut hi = [0; D];
    for k in 0..D {
        hi[k] = cells[k] + if k + 1 < D { layers } else { 0 };
    }
    let mut idx = lo;
    loop {
        // layer: how far outside the tank the cell is (floor and side walls; the top is open)
        let mut layer = 0;
        for k in 0..D {
            let d = if idx[k] < 0 { -idx[k] } else if idx[k] >= cells[k] { idx[k] - cells[k] + 1 } else { 0 };
            layer = layer.max(d);
        }
        let fluid = (0..D).all(|k| idx[k] >= 0 && idx[k] < fluid_cells[k]);
        let kind = if layer == 0 {
            fluid.then_some(Kind::Fluid)
        } else if layer == 1 {
            Some(Kind::Wall)
        } else {
            Some(Kind::Dummy)
        };
        if let Some(kind) = kind {
            p.position.push(std::array::from_fn(|k| (idx[k] as f64 + 0.5) * l0));
            p.velocity.push([0.0; D]);
            p.normal.push([0.0; D]);
            p.kind.push(kind);
            p.group.push(if kind == Kind::Fluid { NO_GROUP } else { 0 });
        }
        // next index, last axis fastest
        let mut k = D;
        loop {
            if k == 0 {
                return p;
            }
            k -= 1;
            idx[k] += 1;
            if idx[k] < hi[k] {
                break;
            }
            idx[k] = lo[k];
        }
    }
}

/// The value of the front end's `operators` key.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Operators {
    Ko96,
    Variational,
}

/// The flat parameters the front end sends (python/mpsflow/case.py, `engine_params`), in SI
/// units, one field a key.
#[derive(Clone, Debug)]
pub struct Flat<const D: usize> {
    pub motions: Vec<RigidMotion<D>>,
    pub l0: f64,
    pub rho0: f64,
    pub nu: f64,
    pub gravity: [f64; D],
    pub re_n: f64,
    pub re_lap: f64,
    pub re_grad: f64,
    pub beta: f64,
    pub source: SourceTerm,
    pub surface: SurfaceDetection,
    pub compressibility: f64,
    pub wall: WallPressure,
    pub gradient: GradientModel,
    pub operators: Operators,
    pub re_variational: f64,
    pub variational_kernel: KernelShape,
    pub variational_correction: bool,
    pub divergence_correction: bool,
    pub calibrate_density: bool,
    pub ignore_surface_deficit: bool,
    pub ghost_air: bool,
    pub air_weight: f64,
    pub dry_walls: bool,
    pub clamp_negative: bool,
    pub collision: Option<CollisionModel>,
    pub dt_max: f64,
    pub courant: f64,
    pub solver: LinearSolver,
    pub tolerance: f64,
    pub max_iterations: usize,
    pub domain_min: [f64; D],
    pub domain_max: [f64; D],
    pub on_escape: EscapePolicy,
    pub max_speed: f64,
}

impl<const D: usize> Flat<D> {
    pub fn max_radius(&self) -> f64 {
        self.engine().max_radius()
    }

    /// The engine's parameters, as the binding maps the front end's dict onto them.
    pub fn engine(&self) -> Parameters<D> {
        let discretisation = match self.operators {
            Operators::Ko96 => Discretisation::Ko96(Ko96Options {
                gradient: self.gradient,
                re_grad: self.re_grad,
                calibrate_density: self.calibrate_density,
            }),
            Operators::Variational => Discretisation::Variational(VariationalOptions {
                radius: self.re_variational,
                kernel: self.variational_kernel,
                force_correction: self.variational_correction,
                divergence_correction: self.divergence_correction,
            }),
        };
        Parameters {
            motions: self.motions.clone(),
            l0: self.l0,
            rho0: self.rho0,
            nu: self.nu,
            gravity: self.gravity,
            re_n: self.re_n,
            re_lap: self.re_lap,
            beta: self.beta,
            discretisation,
            source: self.source,
            surface: self.surface,
            free_surface: if self.ghost_air {
                FreeSurface::GhostAir { air_weight: self.air_weight }
            } else {
                FreeSurface::Dirichlet
            },
            ignore_surface_deficit: self.ignore_surface_deficit,
            compressibility: self.compressibility,
            sound_speed: 0.0,
            wall: self.wall,
            floor: match (self.clamp_negative, self.dry_walls) {
                (false, _) => PressureFloor::None,
                (true, false) => PressureFloor::Clamp,
                (true, true) => PressureFloor::ClampWithDryWalls,
            },
            collision: self.collision,
            shifting: ParticleShifting::None,
            dt_max: self.dt_max,
            courant: self.courant,
            solver: self.solver,
            tolerance: self.tolerance,
            max_iterations: self.max_iterations,
            domain_min: self.domain_min,
            domain_max: self.domain_max,
            on_escape: self.on_escape,
            max_speed: self.max_speed,
        }
    }
}

/// The parameters the front end sends for a case with every default of parameters.py
/// (radii in l0).
pub fn defaults<const D: usize>(l0: f64, cells: [i64; D], fluid_height: f64) -> Flat<D> {
    let mut gravity = [0.0; D];
    gravity[D - 1] = -9.81;
    let re_lap = if D == 2 { 3.1 } else { 2.1 } * l0;
    let (re_n, re_grad, rv) = (2.1 * l0, 2.1 * l0, 2.0 * l0);
    let re_max = re_n.max(re_lap).max(re_grad).max(rv);
    // case.py: u_est = sqrt(2 g h), dt_max = courant l0 / u_est, max_speed = 20 u_est, the
    // domain the tank with its layers and a margin, the open top twice the tank height up
    let u_est = (2.0 * 9.81 * fluid_height).sqrt();
    let shell = ((re_max / l0 + 1e-9).floor() + 1.0) * l0;
    let margin = 2.0 * re_max + shell;
    let mut domain_max: [f64; D] = std::array::from_fn(|k| cells[k] as f64 * l0 + margin);
    domain_max[D - 1] += 2.0 * cells[D - 1] as f64 * l0;
    Flat {
        motions: Vec::new(),
        l0,
        rho0: 1000.0,
        nu: 1e-6,
        gravity,
        re_n,
        re_lap,
        re_grad,
        beta: 0.97,
        source: SourceTerm::Mixed { gamma: 0.01 },
        surface: SurfaceDetection::Density,
        compressibility: 0.0,
        wall: WallPressure::NeumannGravity,
        gradient: GradientModel::Minimum,
        operators: Operators::Variational,
        re_variational: rv,
        variational_kernel: KernelShape::WendlandC2,
        variational_correction: true,
        divergence_correction: true,
        calibrate_density: true,
        ignore_surface_deficit: true,
        ghost_air: true,
        air_weight: 2.0,
        dry_walls: true,
        clamp_negative: true,
        collision: Some(CollisionModel { distance: 0.5 * l0, restitution: 0.2 }),
        dt_max: 0.2 * l0 / u_est,
        courant: 0.2,
        solver: LinearSolver::Auto,
        tolerance: 1e-8,
        max_iterations: 2000,
        domain_min: [-margin; D],
        domain_max,
        on_escape: EscapePolicy::Remove,
        max_speed: 20.0 * u_est,
    }
}
