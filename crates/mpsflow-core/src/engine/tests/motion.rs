//! Moving walls: a tank moving at constant velocity, an accelerating tank.

use super::*;

/// Galilean invariance: a tank and its water moving together at constant velocity give the
/// pressures of the tank at rest (first 20 steps, before the still-water instability), to
/// 1e-6 ρ0 g h — rounding of the shifted coordinates only.
#[test]
fn tank_moving_at_constant_velocity_has_the_pressures_of_the_tank_at_rest() {
    use crate::motion::Profile;
    let u = 0.3;
    let mut moving = moving_tank([Profile::Uniform { velocity: u, acceleration: 0.0, ramp: 0.0 }, Profile::Zero], [u, 0.0]);
    let calibrate = matches!(moving.params.discretisation, Discretisation::Ko96(o) if o.calibrate_density);
    let mut rest = still_tank_with(20, 12, 0.01, WallPressure::NeumannGravity, |p| ko96(p).calibrate_density = calibrate);
    for _ in 0..20 {
        moving.step(1e-3).unwrap();
        rest.step(1e-3).unwrap();
    }
    let (pm, pr) = (moving.particles.in_input_order(&moving.particles.pressure), rest.particles.in_input_order(&rest.particles.pressure));
    let scale = 1000.0 * 9.81 * 0.12;
    let worst = pm.iter().zip(&pr).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    assert!(worst < 1e-6 * scale, "largest pressure difference {worst} Pa");
    let (xm, xr) = (moving.particles.in_input_order(&moving.particles.position), rest.particles.in_input_order(&rest.particles.position));
    for (a, b) in xm.iter().zip(&xr) {
        assert!((a[0] - b[0] - u * 0.02).abs() < 1e-9 && (a[1] - b[1]).abs() < 1e-9);
    }
}

/// Least-squares plane p ≈ c0 + c1 x + c2 y through the fluid particles below `y_max`:
/// (c1, c2) = ∇p of the bulk.
fn pressure_plane_gradient(e: &Engine<2>, y_max: f64) -> [f64; 2] {
    let p = &e.particles;
    let mut m = [[0.0; 3]; 3];
    let mut r = [0.0; 3];
    for i in 0..p.len() {
        if p.kind[i] != Kind::Fluid || p.position[i][1] > y_max {
            continue;
        }
        let f = [1.0, p.position[i][0], p.position[i][1]];
        for a in 0..3 {
            r[a] += f[a] * p.pressure[i];
            for b in 0..3 {
                m[a][b] += f[a] * f[b];
            }
        }
    }
    // Cramer's rule on the 3×3 normal equations
    let det = |m: &[[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det(&m);
    let col = |k: usize| {
        let mut mk = m;
        for a in 0..3 {
            mk[a][k] = r[a];
        }
        det(&mk) / d
    };
    [col(1), col(2)]
}

/// A tank pushed along x with an acceleration a = 2 m/s² switched on over 0.26 s (half a
/// sloshing period of this 0.2 m tank, so that little sloshing is excited). Over
/// t ∈ [0.2, 0.3] s the bulk's pressure gradient, fitted by least squares below 3 l0 under
/// the surface, is ∂p/∂x = −ρ0 a (σ·(g − a) at the side walls; counting the wall's push in
/// n* as well would double it) within 10 %, and ∂p/∂y = −ρ0 g within 5 %.
#[test]
fn accelerating_tank_gets_the_horizontal_pressure_gradient_of_its_acceleration() {
    use crate::motion::Profile;
    let a = 2.0;
    let mut e = moving_tank([Profile::Uniform { velocity: 0.0, acceleration: a, ramp: 0.26 }, Profile::Zero], [0.0, 0.0]);
    let (mut gx, mut gy, mut count, mut walls) = (0.0, 0.0, 0.0, 0.0);
    for step in 1..=300 {
        e.step(1e-3).unwrap();
        if step >= 200 {
            let g = pressure_plane_gradient(&e, 0.09);
            gx += g[0];
            gy += g[1];
            count += 1.0;
            // side-wall particles at mid-depth: left minus right
            let p = &e.particles;
            let shift = p.position.iter().zip(&p.kind).filter(|(_, &k)| k == Kind::Wall).map(|(x, _)| x[0]).fold(f64::INFINITY, f64::min) + 0.005;
            let side = |x0: f64| {
                let v: Vec<f64> = (0..p.len())
                    .filter(|&i| p.kind[i] == Kind::Wall && (p.position[i][0] - shift - x0).abs() < 1e-6 && (p.position[i][1] - 0.06).abs() < 0.016)
                    .map(|i| p.pressure[i])
                    .collect();
                v.iter().sum::<f64>() / v.len() as f64
            };
            walls += side(-0.005) - side(0.205);
        }
    }
    let (gx, gy, walls) = (gx / count, gy / count, walls / count);
    eprintln!("∇p = ({gx:.1}, {gy:.1}) Pa/m; side walls Δp = {walls:.1} Pa (ρ0 a × 0.21 m = {:.1})", 1000.0 * a * 0.21);
    assert!((gx + 1000.0 * a).abs() < 0.10 * 1000.0 * a, "∂p/∂x = {gx} Pa/m, expected {}", -1000.0 * a);
    assert!((gy + 1000.0 * 9.81).abs() < 0.05 * 9810.0, "∂p/∂y = {gy} Pa/m, expected −9810");
}

/// Probes read at the end of every step (a point and a face probe riding the tank, a gauge on
/// it, a force probe on it) leave the state bit for bit as without them: 35 steps in calls of
/// 7 (across a reordering) with probes against 35 in one call without. One row per step at
/// the step's end time; the last row is what a reading of the final state gives.
#[test]
fn probes_read_every_step_and_change_nothing() {
    use crate::motion::Profile;
    use crate::probes::{ForceProbe, PressureProbe, ProbeConstants, ProbeSet, WallSurface, WaterLevelProbe};
    let sway = || [Profile::Sinusoid { amplitude: 0.01, period: 0.3, phase: 0.0, ramp: 0.0 }, Profile::Zero];
    let mut plain = moving_tank(sway(), [0.0; 2]);
    let mut probed = moving_tank(sway(), [0.0; 2]);
    let n = probed.particles.len();
    let surface = WallSurface { area: vec![[0.0, 0.01]; n], area_moment: vec![[0.0; 3]; n] };
    let constants = ProbeConstants { l0: 0.01, floor: 0.0, rho0: 1000.0, gravity: [0.0, -9.81], face_depth: 0.005 };
    let set = ProbeSet::new(
        vec![
            PressureProbe { position: [0.1, 0.02], face: vec![[0.0; 2]], radius: 0.021, group: Some(0) },
            PressureProbe { position: [0.005, 0.05], face: vec![[0.0, -0.004], [0.0, 0.004]], radius: 0.021, group: Some(0) },
        ],
        vec![WaterLevelProbe { horizontal: [0.1, 0.0], radius: 0.01, group: Some(0) }],
        vec![ForceProbe { group: 0, moment_about: [0.1, 0.0] }],
        surface,
        constants,
        n,
    )
    .unwrap();
    let width = set.width();
    probed.set_probes(Some(set));
    let mut reports = Vec::new();
    plain.advance(f64::INFINITY, 35, &mut reports).unwrap();
    let (mut times, mut rows) = (Vec::new(), Vec::new());
    for _ in 0..5 {
        reports.clear();
        probed.advance(f64::INFINITY, 7, &mut reports).unwrap();
        times.extend(reports.iter().map(|r| r.time));
        let mut chunk = Vec::new();
        probed.probes.as_mut().unwrap().take_rows(&mut chunk);
        rows.extend(chunk);
    }
    assert_eq!(plain.particles.position, probed.particles.position);
    assert_eq!(plain.particles.velocity, probed.particles.velocity);
    assert_eq!(plain.particles.pressure, probed.particles.pressure);
    assert_eq!(rows.len(), 35 * (1 + width));
    for (k, t) in times.iter().enumerate() {
        assert_eq!(rows[k * (1 + width)], *t);
    }
    let mut now = vec![0.0; width];
    probed.read_probes(&mut now);
    assert_eq!(&rows[34 * (1 + width) + 1..], &now[..]);
    // the probe near the floor is wet, the gauge sees the water, the floor carries weight
    assert!(now.iter().all(|v| v.is_finite()) && now[0] > 0.0 && now[2] > 0.05 && now[4] < 0.0, "{now:?}");
}
