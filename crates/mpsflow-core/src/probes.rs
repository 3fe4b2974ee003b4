//! Probes read inside the engine at the end of every step: pressure at a point or over a
//! sensor's face, the water level on a vertical line, and the force and moment on a wall
//! group. The definitions are those of the Python front end's `mpsflow.probes` (which reads
//! saved frames), term for term, so that both give the same value to rounding.
//!
//! A probe may ride a moving wall group ([`crate::motion::RigidMotion`]): it is then given in
//! the group's frame at t = 0 and carried by the group's rigid placement x = R X + s at the
//! time of the reading ([`Placement`], from the prescribed motion, the very map the engine
//! moves the group's particles by).
//!
//! Each step's reading is one row (time, values) appended to a buffer kept over steps
//! ([`ProbeSet::rows`], reserved for a call's steps ahead of them); the caller takes the
//! rows when it wants them ([`ProbeSet::take_rows`]).

use crate::error::MpsError;
use crate::motion::{Placement, RigidMotion};
use crate::particles::{Kind, Particles};
use crate::vector::{dot, norm2, sub, Vector};
use rayon::prelude::*;

/// Mean pressure over a sensor's face: at each point x_k of the face the MPS-weighted mean
/// of the fluid and wall particles within the averaging radius r_e,
///
///   p(x_k) = Σ w_ik p_i / Σ w_ik,   w_ik = r_e / max(r_ik, 10⁻⁹ r_e) − 1 for r_ik < r_e,
///
/// (0 where no particle is within r_e: a point in air), and the probe reads the mean of
/// p(x_k) over the face's points, what a transducer of that face reads. A point probe is a
/// face of one point, its centre.
#[derive(Clone, Debug, PartialEq)]
pub struct PressureProbe<const D: usize> {
    /// Centre of the face [m]; on a moving group, in the group's frame at t = 0.
    pub position: Vector<D>,
    /// Points of the face relative to its centre [m] (at least one; a zero row for a point
    /// probe); on a moving group they turn with it, R o.
    pub face: Vec<Vector<D>>,
    /// Averaging radius r_e [m].
    pub radius: f64,
    /// Wall group the probe rides with (None: fixed in space).
    pub group: Option<u32>,
}

/// Water level on the vertical line at `horizontal` (x in 2D, (x, y) in 3D): the top of the
/// highest fluid particle within `radius` of the line horizontally, max z_i + l0/2, or the
/// tank's floor where no fluid particle is near the line. On a moving group the particles are
/// taken back to the group's frame at t = 0, X = Rᵀ (x − s), and the line is taken there: the
/// gauge moves and tilts with the group and reads the elevation above its floor.
#[derive(Clone, Debug, PartialEq)]
pub struct WaterLevelProbe<const D: usize> {
    /// The line's horizontal coordinates [m] (the first D − 1 components; the last unused).
    pub horizontal: Vector<D>,
    /// Horizontal radius [m].
    pub radius: f64,
    /// Wall group the gauge is mounted on (None: fixed in space).
    pub group: Option<u32>,
}

/// Force and moment of the fluid's pressure on the wall particles of one wall group:
///
///   F = −Σ p_i a_i,   M_c = −Σ p_i (b_i − c × a_i),
///
/// a_i the area vector of wall particle i's patch of the surface (into the fluid), b_i its
/// moment of area Σ r × a, c the moment point (fixed in space). Each p_i is first taken to the
/// face the particle stands for, a depth δ in front of it, by the wall condition
/// (1/ρ0) ∂p/∂σ = σ·g (Hattori et al. eq. (60)): p_face = max(p_i + ρ0 δ σ_i·g, 0) where
/// p_i > 0, 0 where p_i = 0 (a dry face), σ_i = a_i / |a_i|. On a moving group a → R a and
/// b → R b + s × R a (3D; in 2D b, the z component, → b + s × R a). In 2D F is per metre of
/// depth and M its z component.
#[derive(Clone, Debug, PartialEq)]
pub struct ForceProbe<const D: usize> {
    pub group: u32,
    /// Moment point c [m].
    pub moment_about: Vector<D>,
}

/// The wall surface of the particles, by input index (the order of the arrays the engine was
/// made from): area vector a (zero for particles that hold no surface) and moment of area b
/// (three components in 3D, the z component first and alone in 2D).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct WallSurface<const D: usize> {
    pub area: Vec<Vector<D>>,
    pub area_moment: Vec<[f64; 3]>,
}

/// What the probes take from the case rather than from the particles.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProbeConstants<const D: usize> {
    /// Particle spacing [m]: a fluid particle's top is l0/2 above its centre.
    pub l0: f64,
    /// Height of the tank's floor [m], the level where no fluid is near a gauge.
    pub floor: f64,
    /// ρ0 [kg/m³] and g [m/s²] of the wall condition that takes a wall particle's pressure
    /// to its face.
    pub rho0: f64,
    pub gravity: Vector<D>,
    /// Depth δ of the wall particles behind the face they stand for [m] (half a spacing on the
    /// generated walls).
    pub face_depth: f64,
}

/// Values of one force probe: D force components, then the moment's (3 in 3D, 1 in 2D).
pub const fn force_width(dim: usize) -> usize {
    if dim == 3 {
        6
    } else {
        3
    }
}

/// Where the points of a pressure probe's face are gathered and which particles lie in their
/// box: kept over steps, one per pressure probe.
#[derive(Clone, Debug, Default)]
struct FaceScratch<const D: usize> {
    points: Vec<Vector<D>>,
    candidates: Vec<u32>,
}

/// Every probe of a run, with the buffer of its per-step rows.
#[derive(Clone, Debug)]
pub struct ProbeSet<const D: usize> {
    pub pressure: Vec<PressureProbe<D>>,
    pub water_level: Vec<WaterLevelProbe<D>>,
    pub force: Vec<ForceProbe<D>>,
    pub surface: WallSurface<D>,
    pub constants: ProbeConstants<D>,
    scratch: Vec<FaceScratch<D>>,
    /// Rows (time, values…) of the steps since the last [`ProbeSet::take_rows`], flat.
    rows: Vec<f64>,
}

impl<const D: usize> ProbeSet<D> {
    /// Checks the probes against `n` particles: positive finite radii, faces of at least one
    /// point, a surface of n rows when there are force probes.
    pub fn new(
        pressure: Vec<PressureProbe<D>>,
        water_level: Vec<WaterLevelProbe<D>>,
        force: Vec<ForceProbe<D>>,
        surface: WallSurface<D>,
        constants: ProbeConstants<D>,
        n: usize,
    ) -> Result<Self, MpsError> {
        let bad = |what: String| Err(MpsError::InvalidInput(what));
        for (k, p) in pressure.iter().enumerate() {
            if !(p.radius > 0.0 && p.radius.is_finite()) {
                return bad(format!("pressure probe {k}: radius must be > 0, got {}", p.radius));
            }
            if p.face.is_empty() {
                return bad(format!("pressure probe {k}: a face needs at least one point"));
            }
        }
        for (k, p) in water_level.iter().enumerate() {
            if !(p.radius > 0.0 && p.radius.is_finite()) {
                return bad(format!("water-level probe {k}: radius must be > 0, got {}", p.radius));
            }
        }
        if !force.is_empty() && (surface.area.len() != n || surface.area_moment.len() != n) {
            return bad(format!(
                "force probes need the wall surface of all {n} particles, got {} area vectors and {} moments",
                surface.area.len(),
                surface.area_moment.len()
            ));
        }
        let scratch = pressure
            .iter()
            .map(|p| FaceScratch { points: Vec::with_capacity(p.face.len()), candidates: Vec::new() })
            .collect();
        Ok(ProbeSet { pressure, water_level, force, surface, constants, scratch, rows: Vec::new() })
    }

    /// Values per reading: pressures, then levels, then the force probes' components.
    pub fn width(&self) -> usize {
        self.pressure.len() + self.water_level.len() + self.force.len() * force_width(D)
    }

    /// Makes room for `steps` more rows, so that the steps append without allocating.
    pub fn reserve_rows(&mut self, steps: usize) {
        self.rows.reserve(steps * (1 + self.width()));
    }

    /// The rows (time, values…) recorded since the last call, flat, row after row; the
    /// buffer keeps its capacity.
    pub fn take_rows(&mut self, out: &mut Vec<f64>) {
        out.clear();
        out.extend_from_slice(&self.rows);
        self.rows.clear();
    }

    /// Appends the row of the state at `time` (the end of a step).
    pub fn record(&mut self, state: &ProbeState<'_, D>, motions: &[RigidMotion<D>], time: f64) {
        let start = self.rows.len();
        self.rows.resize(start + 1 + self.width(), 0.0);
        let mut row = std::mem::take(&mut self.rows);
        row[start] = time;
        self.read(state, motions, time, &mut row[start + 1..]);
        self.rows = row;
    }

    /// The probes' values in the state at `time` into `out` (length [`ProbeSet::width`]).
    pub fn read(&mut self, state: &ProbeState<'_, D>, motions: &[RigidMotion<D>], time: f64, out: &mut [f64]) {
        let (np, nl) = (self.pressure.len(), self.water_level.len());
        let (pressures, rest) = out.split_at_mut(np);
        let (levels, forces) = rest.split_at_mut(nl);
        let placement = |group: Option<u32>| group.and_then(|g| placement_of(motions, g, time));
        // pressure probes in parallel, each with its own scratch (each sum in one order)
        pressures
            .par_iter_mut()
            .zip(self.pressure.par_iter().zip(self.scratch.par_iter_mut()))
            .for_each(|(v, (probe, scratch))| {
                *v = probe.read(state, placement(probe.group).as_ref(), scratch);
            });
        let c = self.constants;
        levels.par_iter_mut().zip(self.water_level.par_iter()).for_each(|(v, probe)| {
            *v = probe.read(state, placement(probe.group).as_ref(), c.l0, c.floor);
        });
        let surface = &self.surface;
        forces
            .par_chunks_mut(force_width(D))
            .zip(self.force.par_iter())
            .for_each(|(v, probe)| probe.read(state, surface, placement(Some(probe.group)).as_ref(), &c, v));
    }
}

/// The particle fields the probes read, in the engine's order.
pub struct ProbeState<'a, const D: usize> {
    pub position: &'a [Vector<D>],
    pub pressure: &'a [f64],
    pub kind: &'a [Kind],
    pub group: &'a [u32],
    /// Input index of each particle (to find its wall surface).
    pub id: &'a [u32],
}

impl<'a, const D: usize> ProbeState<'a, D> {
    /// The fields of `particles`.
    pub fn of(particles: &'a Particles<D>) -> Self {
        let p = particles;
        ProbeState { position: &p.position, pressure: &p.pressure, kind: &p.kind, group: &p.group, id: &p.id }
    }
}

/// The placement at `time` of wall group `group`, if it moves.
pub fn placement_of<const D: usize>(motions: &[RigidMotion<D>], group: u32, time: f64) -> Option<Placement<D>> {
    motions.iter().find(|m| m.group == group).map(|m| m.placement(time))
}

impl<const D: usize> PressureProbe<D> {
    /// The probe's reading (see the type's doc); `scratch` holds the face's points and the
    /// particles in their box, widened by the radius.
    fn read(&self, state: &ProbeState<'_, D>, placement: Option<&Placement<D>>, scratch: &mut FaceScratch<D>) -> f64 {
        let centre = placement.map_or(self.position, |pl| pl.apply(&self.position));
        scratch.points.clear();
        for o in &self.face {
            let o = placement.map_or(*o, |pl| pl.rotate(o));
            let mut x = centre;
            for k in 0..D {
                x[k] += o[k];
            }
            scratch.points.push(x);
        }
        pressure_over_face(state, &scratch.points, self.radius, &mut scratch.candidates)
    }
}

/// The mean over `points` of the MPS-weighted mean pressure within `radius` of each (see
/// [`PressureProbe`]); `candidates` receives the fluid and wall particles inside the box of
/// the points widened by `radius` (each bound inclusive), in the engine's order.
pub fn pressure_over_face<const D: usize>(
    state: &ProbeState<'_, D>,
    points: &[Vector<D>],
    radius: f64,
    candidates: &mut Vec<u32>,
) -> f64 {
    let mut lo = [f64::INFINITY; D];
    let mut hi = [f64::NEG_INFINITY; D];
    for x in points {
        for k in 0..D {
            lo[k] = lo[k].min(x[k]);
            hi[k] = hi[k].max(x[k]);
        }
    }
    for k in 0..D {
        lo[k] -= radius;
        hi[k] += radius;
    }
    candidates.clear();
    for (i, x) in state.position.iter().enumerate() {
        if (0..D).all(|k| x[k] >= lo[k] && x[k] <= hi[k]) && state.kind[i].has_pressure() {
            candidates.push(i as u32);
        }
    }
    if candidates.is_empty() {
        return 0.0;
    }
    let guard = 1e-9 * radius;
    let mut total = 0.0;
    for c in points {
        let (mut sw, mut pw) = (0.0, 0.0);
        for &i in candidates.iter() {
            let r = norm2(&sub(&state.position[i as usize], c)).sqrt();
            if r < radius {
                let w = radius / r.max(guard) - 1.0;
                sw += w;
                pw += w * state.pressure[i as usize];
            }
        }
        if sw > 0.0 {
            total += pw / sw;
        }
    }
    total / points.len() as f64
}

impl<const D: usize> WaterLevelProbe<D> {
    /// The gauge's reading (see the type's doc).
    fn read(&self, state: &ProbeState<'_, D>, placement: Option<&Placement<D>>, l0: f64, floor: f64) -> f64 {
        let (h, r2) = (&self.horizontal, self.radius * self.radius);
        let mut top = f64::NEG_INFINITY;
        for (i, x) in state.position.iter().enumerate() {
            if state.kind[i] != Kind::Fluid {
                continue;
            }
            let x = placement.map_or(*x, |pl| pl.to_frame(x));
            if (0..D - 1).any(|k| (x[k] - h[k]).abs() > self.radius) {
                continue;
            }
            let mut d2 = 0.0;
            for k in 0..D - 1 {
                d2 += (x[k] - h[k]) * (x[k] - h[k]);
            }
            if d2 <= r2 {
                top = top.max(x[D - 1]);
            }
        }
        if top == f64::NEG_INFINITY {
            floor
        } else {
            top + 0.5 * l0
        }
    }
}

impl<const D: usize> ForceProbe<D> {
    /// F then M (see the type's doc) into `out` ([`force_width`] values).
    fn read(
        &self,
        state: &ProbeState<'_, D>,
        surface: &WallSurface<D>,
        placement: Option<&Placement<D>>,
        c: &ProbeConstants<D>,
        out: &mut [f64],
    ) {
        let mut force = [0.0; D];
        let mut moment = [0.0; 3];
        let m = &self.moment_about;
        for (i, &k) in state.kind.iter().enumerate() {
            if k != Kind::Wall || state.group[i] != self.group {
                continue;
            }
            let input = state.id[i] as usize;
            let (mut a, mut b) = (surface.area[input], surface.area_moment[input]);
            if let Some(pl) = placement {
                a = pl.rotate(&a);
                b = if D == 3 {
                    let rb = pl.rotate(&std::array::from_fn::<f64, D, _>(|k| b[k]));
                    let sa = cross3(&lift(&pl.shift), &lift(&a));
                    [rb[0] + sa[0], rb[1] + sa[1], rb[2] + sa[2]]
                } else {
                    [b[0] + (pl.shift[0] * a[1] - pl.shift[1] * a[0]), 0.0, 0.0]
                };
            }
            let mut p = state.pressure[i];
            p = if p > 0.0 {
                let norm = norm2(&a).sqrt();
                let scale = if norm > 0.0 { norm } else { 1.0 };
                let sigma_g = dot(&std::array::from_fn::<f64, D, _>(|k| a[k] / scale), &c.gravity);
                (p + c.rho0 * c.face_depth * sigma_g).max(0.0)
            } else {
                0.0
            };
            for k in 0..D {
                force[k] += p * a[k];
            }
            if D == 3 {
                let ca = cross3(&lift(m), &lift(&a));
                for k in 0..3 {
                    moment[k] += p * (b[k] - ca[k]);
                }
            } else {
                moment[0] += p * (b[0] - (m[0] * a[1] - m[1] * a[0]));
            }
        }
        for k in 0..D {
            out[k] = -force[k];
        }
        for k in 0..force_width(D) - D {
            out[D + k] = -moment[k];
        }
    }
}

fn lift<const D: usize>(v: &Vector<D>) -> [f64; 3] {
    let mut o = [0.0; 3];
    o[..D].copy_from_slice(&v[..D]);
    o
}

fn cross3(u: &[f64; 3], v: &[f64; 3]) -> [f64; 3] {
    [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::Profile;

    fn state<'a, const D: usize>(
        position: &'a [Vector<D>],
        pressure: &'a [f64],
        kind: &'a [Kind],
        group: &'a [u32],
        id: &'a [u32],
    ) -> ProbeState<'a, D> {
        ProbeState { position, pressure, kind, group, id }
    }

    /// Two particles within the radius of a point probe: the weighted mean of their pressures
    /// with w = r_e/r − 1 (here 1 and 3), a dummy particle and one beyond the radius left out.
    #[test]
    fn point_probe_is_the_weighted_mean_of_fluid_and_wall_pressures() {
        let x = [[0.5, 0.0], [0.0, 0.25], [0.1, 0.0], [1.2, 0.0]];
        let p = [10.0, 30.0, 1e6, 1e6];
        let kind = [Kind::Fluid, Kind::Wall, Kind::Dummy, Kind::Fluid];
        let (g, id) = ([crate::particles::NO_GROUP; 4], [0, 1, 2, 3]);
        let s = state(&x, &p, &kind, &g, &id);
        let mut candidates = Vec::new();
        let v = pressure_over_face(&s, &[[0.0, 0.0]], 1.0, &mut candidates);
        assert!((v - (1.0 * 10.0 + 3.0 * 30.0) / 4.0).abs() < 1e-14, "{v}");
        // a face of two points, one in air: the mean counts it as 0
        let v2 = pressure_over_face(&s, &[[0.0, 0.0], [0.0, 5.0]], 1.0, &mut candidates);
        assert!((v2 - 0.5 * v).abs() < 1e-14, "{v2}");
        assert_eq!(pressure_over_face(&s, &[[4.0, 4.0]], 1.0, &mut candidates), 0.0);
    }

    #[test]
    fn water_level_is_the_top_of_the_highest_fluid_particle_near_the_line() {
        let x = [[0.0, 0.3], [0.05, 0.5], [0.5, 0.9], [0.0, 2.0]];
        let p = [0.0; 4];
        let kind = [Kind::Fluid, Kind::Fluid, Kind::Fluid, Kind::Wall];
        let (g, id) = ([crate::particles::NO_GROUP; 4], [0, 1, 2, 3]);
        let s = state(&x, &p, &kind, &g, &id);
        let gauge = WaterLevelProbe { horizontal: [0.0, 0.0], radius: 0.1, group: None };
        assert_eq!(gauge.read(&s, None, 0.02, -1.0), 0.5 + 0.01);
        let dry = WaterLevelProbe { horizontal: [2.0, 0.0], radius: 0.1, group: None };
        assert_eq!(dry.read(&s, None, 0.02, -1.0), -1.0);
    }

    /// One wall patch of area vector (0, 0.1) (facing up) at pressure 500 Pa under g = −9.81 ŷ
    /// with δ = 0.01 m: p_face = 500 − 1000·0.01·9.81, F = −p_face a, M about the origin from
    /// b = 0.3 (the patch's moment of area) less c × a; a dry patch (p = 0) adds nothing.
    #[test]
    fn force_on_a_patch_is_minus_the_face_pressure_times_its_area() {
        let x = [[0.3, 0.0], [0.5, 0.0], [0.0, 0.5]];
        let p = [500.0, 0.0, 900.0];
        let kind = [Kind::Wall, Kind::Wall, Kind::Fluid];
        let (g, id) = ([0, 0, crate::particles::NO_GROUP], [0, 1, 2]);
        let s = state(&x, &p, &kind, &g, &id);
        let surface = WallSurface { area: vec![[0.0, 0.1], [0.0, 0.1], [0.0; 2]], area_moment: vec![[0.03, 0.0, 0.0], [0.05, 0.0, 0.0], [0.0; 3]] };
        let c = ProbeConstants { l0: 0.02, floor: 0.0, rho0: 1000.0, gravity: [0.0, -9.81], face_depth: 0.01 };
        let probe = ForceProbe { group: 0, moment_about: [0.1, 0.0] };
        let mut out = [0.0; 3];
        probe.read(&s, &surface, None, &c, &mut out);
        let pf = 500.0 - 1000.0 * 0.01 * 9.81;
        assert!(out[0].abs() < 1e-15 && (out[1] + pf * 0.1).abs() < 1e-12, "{out:?}");
        // b − c × a = 0.03 − (0.1·0.1 − 0) = 0.02
        assert!((out[2] + pf * 0.02).abs() < 1e-12, "{out:?}");
    }

    /// The placement of a motion carries every initial point where the motion's own state
    /// puts it, to rounding, in 2D and 3D; to_frame undoes it.
    #[test]
    fn placement_is_the_motion_of_the_particles() {
        let m2 = RigidMotion::<2> {
            group: 0,
            translation: [Profile::Sinusoid { amplitude: 0.05, period: 0.7, phase: 0.3, ramp: 0.0 }, Profile::Zero],
            rotation: Profile::Sinusoid { amplitude: 0.2, period: 0.9, phase: 0.1, ramp: 0.0 },
            axis: [0.0, 0.0, 1.0],
            pivot: [0.2, 0.1],
        };
        let m3 = RigidMotion::<3> {
            group: 0,
            translation: [Profile::Zero, Profile::Uniform { velocity: 0.3, acceleration: 1.0, ramp: 0.0 }, Profile::Zero],
            rotation: Profile::Sinusoid { amplitude: 0.4, period: 0.5, phase: 0.0, ramp: 0.1 },
            axis: [1.0, 1.0, 0.3],
            pivot: [0.2, 0.2, 0.1],
        };
        for t in [0.0, 0.13, 0.61] {
            for x0 in [[0.0, 0.0], [0.4, -0.3], [1.0, 2.0]] {
                let pl = m2.placement(t);
                let (a, b) = (pl.apply(&x0), m2.state(t, &x0, &[0.0; 2]).position);
                assert!((0..2).all(|k| (a[k] - b[k]).abs() < 1e-15), "{a:?} {b:?}");
                let back = pl.to_frame(&a);
                assert!((0..2).all(|k| (back[k] - x0[k]).abs() < 1e-15));
            }
            for x0 in [[0.0, 0.0, 0.0], [0.4, -0.3, 0.2], [1.0, 2.0, -0.5]] {
                let pl = m3.placement(t);
                let (a, b) = (pl.apply(&x0), m3.state(t, &x0, &[0.0; 3]).position);
                assert!((0..3).all(|k| (a[k] - b[k]).abs() < 1e-14), "{a:?} {b:?}");
                let back = pl.to_frame(&a);
                assert!((0..3).all(|k| (back[k] - x0[k]).abs() < 1e-14));
            }
        }
    }
}
