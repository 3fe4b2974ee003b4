//! # mpsflow-core
//!
//! A Moving Particle Semi-implicit (MPS) solver for incompressible free-surface flow
//! (Koshizuka & Oka 1996), with the pressure Poisson equation of Hattori, Seta, Shibata &
//! Koshizuka, *A new derivation of pressure Poisson equation in MPS*, eq. (59), and its wall
//! condition, eq. (60).
//!
//! The engine is generic over the spatial dimension `D` (2 or 3) through const generics: one
//! code path serves both. It knows nothing of files or Python: it takes particle arrays and a
//! [`Parameters`] struct and advances them in time ([`Engine::step`]).
//!
//! Layout: structure of arrays ([`Particles`]); every per-particle loop is a rayon parallel
//! iterator; every buffer used inside a step is allocated once and reused, so the step loop does
//! not allocate once the buffers have reached their working size.

pub mod collision;
pub mod csr;
pub mod distributed;
pub mod engine;
pub mod error;
pub mod kernel;
pub mod linalg;
pub mod motion;
pub mod neighbours;
pub mod operators;
pub mod params;
pub mod particles;
pub mod ppe;
pub mod probes;
pub mod scheme;
pub mod vector;

pub use engine::{Engine, PhaseTimes, StepReport};
pub use error::{MpsError, SolverFailure};
pub use kernel::{KernelShape, LatticeConstants, VariationalKernel};
pub use motion::{Placement, Profile, RigidMotion};
pub use params::{CollisionModel, EscapePolicy, Parameters, SurfaceDetection};
pub use ppe::{LinearSolver, SourceTerm};
pub use scheme::{
    Discretisation, FreeSurface, GradientModel, Ko96Options, ParticleShifting, PressureFloor, VariationalOptions,
    WallPressure,
};
pub use particles::{Kind, Particles};
