//! Prescribed rigid motion of wall groups (sway and roll of tanks, piston and flap wave makers).
//!
//! A group's wall and dummy particles move rigidly: with X0 a particle's initial position, c
//! the pivot, s(t) the translation and θ(t) the rotation angle about `axis` through c,
//!
//!   x(t) = c + s(t) − s(0) + R(θ(t) − θ(0)) (X0 − c),
//!   v(t) = ṡ + θ̇ e × ρ,   a(t) = s̈ + θ̈ e × ρ + θ̇² e × (e × ρ),   ρ = R (X0 − c),
//!
//! and the wall normals turn with R. Each of s's components and θ is a [`Profile`] of time with
//! exact first and second derivatives, so that the Neumann wall condition can use the wall's
//! acceleration, (1/ρ0) ∂p/∂σ = σ·(g − a) (Hattori et al. eq. (60) in the wall's frame).

use crate::vector::Vector;

/// A scalar function of time with its first two derivatives.
#[derive(Clone, Debug, PartialEq)]
pub enum Profile {
    /// Always 0.
    Zero,
    /// Constant velocity v plus an acceleration a that is switched on smoothly over t_r:
    /// s̈ = a r(t), r = (1 − cos(π t/t_r))/2 for t < t_r and 1 after; ṡ(0) = v, s(0) = 0
    /// (s = v t + a t²/2 when t_r = 0).
    Uniform { velocity: f64, acceleration: f64, ramp: f64 },
    /// s(t) = r(t) A sin(2π t/T + φ), with the ramp r(t) = (1 − cos(π t/t_r))/2 for t < t_r and
    /// 1 after (r = 1 throughout when t_r = 0): the motion starts without a jerk.
    Sinusoid { amplitude: f64, period: f64, phase: f64, ramp: f64 },
    /// Cubic Hermite interpolation of (t_k, s_k) with Catmull–Rom slopes (one-sided at the
    /// ends): continuous velocity, piecewise-linear acceleration; constant s_0 before t_0 and
    /// constant s_last after the last time.
    Table { times: Vec<f64>, values: Vec<f64> },
}

impl Profile {
    /// (s, ṡ, s̈) at time t.
    pub fn eval(&self, t: f64) -> (f64, f64, f64) {
        match self {
            Profile::Zero => (0.0, 0.0, 0.0),
            Profile::Uniform { velocity, acceleration, ramp } => {
                let (v, a, tr) = (*velocity, *acceleration, *ramp);
                if tr <= 0.0 || t >= tr {
                    // From the end of the ramp on: s(t_r), ṡ(t_r) = v + a t_r/2, then constant a.
                    let (s_r, v_r) = if tr > 0.0 {
                        let k = std::f64::consts::PI / tr;
                        (v * tr + 0.5 * a * (0.5 * tr * tr - 2.0 / (k * k)), v + 0.5 * a * tr)
                    } else {
                        (0.0, v)
                    };
                    let u = if tr > 0.0 { t - tr } else { t };
                    (s_r + v_r * u + 0.5 * a * u * u, v_r + a * u, a)
                } else if t <= 0.0 {
                    (v * t, v, 0.0)
                } else {
                    let k = std::f64::consts::PI / tr;
                    let (sn, cs) = (k * t).sin_cos();
                    // ∫r = (t − sin(kt)/k)/2, ∫∫r = (t²/2 + (cos(kt) − 1)/k²)/2
                    (v * t + 0.5 * a * (0.5 * t * t + (cs - 1.0) / (k * k)), v + 0.5 * a * (t - sn / k), 0.5 * a * (1.0 - cs))
                }
            }
            Profile::Sinusoid { amplitude, period, phase, ramp } => {
                let w = 2.0 * std::f64::consts::PI / period;
                let (sn, cs) = (w * t + phase).sin_cos();
                let (f, df, ddf) = (amplitude * sn, amplitude * w * cs, -amplitude * w * w * sn);
                let (r, dr, ddr) = ramp_factor(t, *ramp);
                (r * f, dr * f + r * df, ddr * f + 2.0 * dr * df + r * ddf)
            }
            Profile::Table { times, values } => hermite(times, values, t),
        }
    }

    /// Checks the profile's numbers; the message names the problem.
    pub fn validate(&self) -> Result<(), String> {
        match self {
            Profile::Zero => Ok(()),
            Profile::Uniform { velocity, acceleration, ramp } => {
                if velocity.is_finite() && acceleration.is_finite() && ramp.is_finite() && *ramp >= 0.0 {
                    Ok(())
                } else {
                    Err("velocity and acceleration must be finite and ramp ≥ 0".into())
                }
            }
            Profile::Sinusoid { amplitude, period, phase, ramp } => {
                if !(period.is_finite() && *period > 0.0) {
                    Err(format!("period must be > 0, got {period}"))
                } else if !(amplitude.is_finite() && phase.is_finite() && ramp.is_finite() && *ramp >= 0.0) {
                    Err("amplitude and phase must be finite and ramp ≥ 0".into())
                } else {
                    Ok(())
                }
            }
            Profile::Table { times, values } => {
                if times.len() != values.len() || times.len() < 2 {
                    return Err(format!("a table needs ≥ 2 rows of equal length, got {} times, {} values", times.len(), values.len()));
                }
                if let Some(k) = (1..times.len()).find(|&k| !(times[k] > times[k - 1])) {
                    return Err(format!("table times must increase: row {k} has {} after {}", times[k], times[k - 1]));
                }
                if times.iter().chain(values.iter()).any(|v| !v.is_finite()) {
                    return Err("non-finite table entry".into());
                }
                Ok(())
            }
        }
    }
}

fn ramp_factor(t: f64, ramp: f64) -> (f64, f64, f64) {
    if ramp <= 0.0 || t >= ramp {
        return (1.0, 0.0, 0.0);
    }
    if t <= 0.0 {
        return (0.0, 0.0, 0.0);
    }
    let k = std::f64::consts::PI / ramp;
    let (sn, cs) = (k * t).sin_cos();
    (0.5 * (1.0 - cs), 0.5 * k * sn, 0.5 * k * k * cs)
}

fn hermite(times: &[f64], values: &[f64], t: f64) -> (f64, f64, f64) {
    let n = times.len();
    if t <= times[0] {
        return (values[0], 0.0, 0.0);
    }
    if t >= times[n - 1] {
        return (values[n - 1], 0.0, 0.0);
    }
    let k = times.partition_point(|&tk| tk <= t) - 1;
    let slope = |i: usize| -> f64 {
        let (a, b) = (i.saturating_sub(1), (i + 1).min(n - 1));
        (values[b] - values[a]) / (times[b] - times[a])
    };
    let h = times[k + 1] - times[k];
    let u = (t - times[k]) / h;
    let (p0, p1, m0, m1) = (values[k], values[k + 1], slope(k) * h, slope(k + 1) * h);
    let (u2, u3) = (u * u, u * u * u);
    let s = (2.0 * u3 - 3.0 * u2 + 1.0) * p0 + (u3 - 2.0 * u2 + u) * m0 + (-2.0 * u3 + 3.0 * u2) * p1 + (u3 - u2) * m1;
    let ds = (6.0 * u2 - 6.0 * u) * p0 + (3.0 * u2 - 4.0 * u + 1.0) * m0 + (-6.0 * u2 + 6.0 * u) * p1 + (3.0 * u2 - 2.0 * u) * m1;
    let dds = (12.0 * u - 6.0) * p0 + (6.0 * u - 4.0) * m0 + (-12.0 * u + 6.0) * p1 + (6.0 * u - 2.0) * m1;
    (s, ds / h, dds / (h * h))
}

/// Rigid motion of one wall group (see the module doc).
#[derive(Clone, Debug, PartialEq)]
pub struct RigidMotion<const D: usize> {
    /// Wall group index (the `group` of the particles it moves).
    pub group: u32,
    /// Translation, one profile per axis [m].
    pub translation: [Profile; D],
    /// Rotation angle [rad] about `axis` (3D; 2D rotates about z) through `pivot`.
    pub rotation: Profile,
    pub axis: [f64; 3],
    pub pivot: Vector<D>,
}

/// Position, velocity, acceleration and turned normal of one particle.
pub struct RigidState<const D: usize> {
    pub position: Vector<D>,
    pub velocity: Vector<D>,
    pub acceleration: Vector<D>,
    pub normal: Vector<D>,
}

impl<const D: usize> RigidMotion<D> {
    pub fn validate(&self) -> Result<(), String> {
        for (k, p) in self.translation.iter().enumerate() {
            p.validate().map_err(|e| format!("group {} translation[{k}]: {e}", self.group))?;
        }
        self.rotation.validate().map_err(|e| format!("group {} rotation: {e}", self.group))?;
        let len = self.axis.iter().map(|a| a * a).sum::<f64>().sqrt();
        if D == 3 && !(len > 0.0 && len.is_finite()) && self.rotation != Profile::Zero {
            return Err(format!("group {}: rotation axis must be a non-zero vector", self.group));
        }
        Ok(())
    }

    /// State at time t of the particle that started at `x0` with normal `n0`.
    pub fn state(&self, t: f64, x0: &Vector<D>, n0: &Vector<D>) -> RigidState<D> {
        let mut s = [0.0; D];
        let mut ds = [0.0; D];
        let mut dds = [0.0; D];
        for k in 0..D {
            let (a, b, c) = self.translation[k].eval(t);
            s[k] = a - self.translation[k].eval(0.0).0;
            ds[k] = b;
            dds[k] = c;
        }
        let (th, w, dw) = self.rotation.eval(t);
        let theta = th - self.rotation.eval(0.0).0;
        let e = self.unit_axis();
        let mut arm = [0.0; D];
        for k in 0..D {
            arm[k] = x0[k] - self.pivot[k];
        }
        let rho = rotate(&e, theta, &arm);
        let e_x_rho = cross(&e, &rho);
        let e_x_e_x_rho = cross(&e, &e_x_rho);
        let mut st = RigidState { position: [0.0; D], velocity: [0.0; D], acceleration: [0.0; D], normal: rotate(&e, theta, n0) };
        for k in 0..D {
            st.position[k] = self.pivot[k] + s[k] + rho[k];
            st.velocity[k] = ds[k] + w * e_x_rho[k];
            st.acceleration[k] = dds[k] + dw * e_x_rho[k] + w * w * e_x_e_x_rho[k];
        }
        st
    }

    /// The group's rigid placement at time t, x = R X0 + s for every particle of the group
    /// (X0 its initial position): R = R(θ(t) − θ(0)) about `axis`, and s = c + s(t) − s(0) − R c
    /// from x(t) = c + s(t) − s(0) + R (X0 − c) (the module doc). R's columns are the turned
    /// unit vectors, by the same rotation [`RigidMotion::state`] turns the particles with.
    pub fn placement(&self, t: f64) -> Placement<D> {
        let theta = self.rotation.eval(t).0 - self.rotation.eval(0.0).0;
        let e = self.unit_axis();
        let mut rotation = [[0.0; D]; D];
        for j in 0..D {
            let mut unit = [0.0; D];
            unit[j] = 1.0;
            let column = rotate(&e, theta, &unit);
            for k in 0..D {
                rotation[k][j] = column[k];
            }
        }
        let placement = Placement { rotation, shift: [0.0; D] };
        let turned_pivot = placement.rotate(&self.pivot);
        let mut shift = [0.0; D];
        for k in 0..D {
            shift[k] = self.pivot[k] + (self.translation[k].eval(t).0 - self.translation[k].eval(0.0).0) - turned_pivot[k];
        }
        Placement { shift, ..placement }
    }

    fn unit_axis(&self) -> [f64; 3] {
        if D == 2 {
            return [0.0, 0.0, 1.0];
        }
        let len = self.axis.iter().map(|a| a * a).sum::<f64>().sqrt();
        if len > 0.0 {
            self.axis.map(|a| a / len)
        } else {
            [0.0, 0.0, 1.0]
        }
    }
}

/// A rigid placement x = R X + s: R a rotation (row-major, `rotation[k][j]` = R_kj), s a shift.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Placement<const D: usize> {
    pub rotation: [[f64; D]; D],
    pub shift: Vector<D>,
}

impl<const D: usize> Placement<D> {
    /// R v.
    pub fn rotate(&self, v: &Vector<D>) -> Vector<D> {
        std::array::from_fn(|k| {
            let mut s = 0.0;
            for j in 0..D {
                s += self.rotation[k][j] * v[j];
            }
            s
        })
    }
    /// R X + s.
    pub fn apply(&self, x: &Vector<D>) -> Vector<D> {
        let r = self.rotate(x);
        std::array::from_fn(|k| r[k] + self.shift[k])
    }
    /// Rᵀ (x − s): the point of the group's frame at t = 0 that is at x now.
    pub fn to_frame(&self, x: &Vector<D>) -> Vector<D> {
        std::array::from_fn(|j| {
            let mut s = 0.0;
            for k in 0..D {
                s += (x[k] - self.shift[k]) * self.rotation[k][j];
            }
            s
        })
    }
}

fn lift<const D: usize>(v: &Vector<D>) -> [f64; 3] {
    let mut o = [0.0; 3];
    o[..D].copy_from_slice(&v[..D]);
    o
}

fn drop_to<const D: usize>(v: [f64; 3]) -> Vector<D> {
    let mut o = [0.0; D];
    o.copy_from_slice(&v[..D]);
    o
}

/// e × v (v lifted to 3D; in 2D e = z and the result stays in the plane).
fn cross<const D: usize>(e: &[f64; 3], v: &Vector<D>) -> Vector<D> {
    let v = lift(v);
    drop_to([e[1] * v[2] - e[2] * v[1], e[2] * v[0] - e[0] * v[2], e[0] * v[1] - e[1] * v[0]])
}

/// Rodrigues' rotation of v by θ about the unit axis e.
fn rotate<const D: usize>(e: &[f64; 3], theta: f64, v: &Vector<D>) -> Vector<D> {
    if theta == 0.0 {
        return *v;
    }
    let (sn, cs) = theta.sin_cos();
    let u = lift(v);
    let exu = [e[1] * u[2] - e[2] * u[1], e[2] * u[0] - e[0] * u[2], e[0] * u[1] - e[1] * u[0]];
    let edu = e[0] * u[0] + e[1] * u[1] + e[2] * u[2];
    let mut o = [0.0; 3];
    for k in 0..3 {
        o[k] = u[k] * cs + exu[k] * sn + e[k] * edu * (1.0 - cs);
    }
    drop_to(o)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Central differences of s and ṡ against the exact ṡ and s̈.
    fn check_derivatives(p: &Profile, ts: &[f64]) {
        let h = 1e-5;
        for &t in ts {
            let (s0, v0, a0) = p.eval(t);
            let (sp, vp, _) = p.eval(t + h);
            let (sm, vm, _) = p.eval(t - h);
            assert!(((sp - sm) / (2.0 * h) - v0).abs() < 1e-6 * (1.0 + v0.abs()), "{p:?} ṡ at {t}");
            assert!(((vp - vm) / (2.0 * h) - a0).abs() < 1e-4 * (1.0 + a0.abs()), "{p:?} s̈ at {t}");
            assert!(s0.is_finite());
        }
    }

    #[test]
    fn profiles_have_their_exact_derivatives() {
        check_derivatives(&Profile::Uniform { velocity: 0.3, acceleration: 2.0, ramp: 0.0 }, &[0.1, 1.0]);
        let ramped = Profile::Uniform { velocity: 0.3, acceleration: 2.0, ramp: 0.5 };
        check_derivatives(&ramped, &[0.1, 0.3, 0.499, 0.501, 1.0]);
        // Continuous across the end of the ramp.
        let (a, b) = (ramped.eval(0.5 - 1e-9), ramped.eval(0.5 + 1e-9));
        assert!((a.0 - b.0).abs() < 1e-8 && (a.1 - b.1).abs() < 1e-8 && (a.2 - b.2).abs() < 1e-6);
        let sway = Profile::Sinusoid { amplitude: 0.032, period: 1.3, phase: 0.4, ramp: 0.65 };
        check_derivatives(&sway, &[0.05, 0.3, 0.6, 0.9, 2.0]);
        let table = Profile::Table { times: vec![0.0, 0.5, 1.0, 2.0], values: vec![0.0, 0.1, -0.05, 0.2] };
        check_derivatives(&table, &[0.2, 0.7, 1.3, 1.9]);
        // The table passes through its rows.
        for (t, v) in [(0.5, 0.1), (1.0, -0.05), (2.0, 0.2)] {
            assert!((table.eval(t).0 - v).abs() < 1e-12);
        }
    }

    #[test]
    fn ramp_starts_at_rest_and_reaches_the_sinusoid() {
        let p = Profile::Sinusoid { amplitude: 1.0, period: 1.0, phase: 0.0, ramp: 2.0 };
        assert_eq!(p.eval(0.0), (0.0, 0.0, 0.0));
        let q = Profile::Sinusoid { amplitude: 1.0, period: 1.0, phase: 0.0, ramp: 0.0 };
        assert_eq!(p.eval(2.5), q.eval(2.5));
    }

    /// A rotation about z by θ̇ t in 2D: |x − c| is kept, v = θ̇ e × ρ, a = −θ̇² ρ (centripetal).
    #[test]
    fn rotation_is_rigid_with_centripetal_acceleration() {
        let m = RigidMotion::<2> {
            group: 0,
            translation: [Profile::Zero, Profile::Zero],
            rotation: Profile::Uniform { velocity: 2.0, acceleration: 0.0, ramp: 0.0 },
            axis: [0.0, 0.0, 1.0],
            pivot: [1.0, 0.0],
        };
        let st = m.state(0.25, &[2.0, 0.0], &[0.0, 1.0]);
        let rho = [st.position[0] - 1.0, st.position[1]];
        assert!(((rho[0] * rho[0] + rho[1] * rho[1]).sqrt() - 1.0).abs() < 1e-14);
        assert!((rho[0] - 0.5f64.cos()).abs() < 1e-14 && (rho[1] - 0.5f64.sin()).abs() < 1e-14);
        assert!((st.velocity[0] + 2.0 * rho[1]).abs() < 1e-14 && (st.velocity[1] - 2.0 * rho[0]).abs() < 1e-14);
        assert!((st.acceleration[0] + 4.0 * rho[0]).abs() < 1e-13 && (st.acceleration[1] + 4.0 * rho[1]).abs() < 1e-13);
        assert!((st.normal[0] + 0.5f64.sin()).abs() < 1e-14 && (st.normal[1] - 0.5f64.cos()).abs() < 1e-14);
    }

    #[test]
    fn translation_is_relative_to_the_start() {
        let m = RigidMotion::<3> {
            group: 1,
            translation: [
                Profile::Sinusoid { amplitude: 0.1, period: 1.0, phase: 1.0, ramp: 0.0 },
                Profile::Zero,
                Profile::Zero,
            ],
            rotation: Profile::Zero,
            axis: [0.0, 0.0, 0.0],
            pivot: [0.0; 3],
        };
        assert!(m.validate().is_ok());
        let st = m.state(0.0, &[1.0, 2.0, 3.0], &[1.0, 0.0, 0.0]);
        assert_eq!(st.position, [1.0, 2.0, 3.0]);
        assert_eq!(st.normal, [1.0, 0.0, 0.0]);
    }
}
