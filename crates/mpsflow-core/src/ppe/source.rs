//! Source terms b of the pressure Poisson equation ∇²p = b, one small function each, per
//! particle. Each raises pressure where the fluid is compressed (n* > n0) or converging
//! (∇·v* < 0): b < 0 there, so p is a local maximum.

/// Hattori, Seta, Shibata & Koshizuka, eq. (59):
/// b = (ρ0 − ρ*)/Δt² + ((ρ0 − ρ*)/Δt) ∇·v*,  ρ* = ρ0 n*/n0.
/// Equivalently the standard source multiplied by (1 + Δt ∇·v*).
#[inline]
pub fn hattori(rho0: f64, n_star: f64, n0: f64, div_v_star: f64, dt: f64) -> f64 {
    let drho = rho0 - rho0 * n_star / n0;
    drho / (dt * dt) + drho / dt * div_v_star
}

/// Koshizuka & Oka (1996) eq. (19), with a relaxation factor α (1 = original):
/// b = −α (ρ0/Δt²)(n* − n0)/n0.
#[inline]
pub fn standard(rho0: f64, n_star: f64, n0: f64, dt: f64, relaxation: f64) -> f64 {
    -relaxation * rho0 / (dt * dt) * (n_star - n0) / n0
}

/// Tanaka & Masunaga (2010), J. Comput. Phys. 229, 4279–4290, eq. (13):
/// b = (ρ0/Δt) ∇·v* − γ (ρ0/Δt²)(n^k − n0)/n0, with n^k the number density at the start of the
/// step.
#[inline]
pub fn mixed(rho0: f64, n_start: f64, n0: f64, div_v_star: f64, dt: f64, gamma: f64) -> f64 {
    rho0 / dt * div_v_star - gamma * rho0 / (dt * dt) * (n_start - n0) / n0
}

#[cfg(test)]
mod tests {
    use super::*;
    const RHO0: f64 = 1000.0;
    const N0: f64 = 6.5;
    const DT: f64 = 1e-3;

    // b < 0 ⇒ ∇²p < 0 ⇒ p is a local maximum: pressure rises.
    #[test]
    fn hattori_raises_pressure_when_compressed() {
        assert!(hattori(RHO0, 1.01 * N0, N0, 0.0, DT) < 0.0);
        assert!(hattori(RHO0, 0.99 * N0, N0, 0.0, DT) > 0.0);
        assert_eq!(hattori(RHO0, N0, N0, -5.0, DT), 0.0);
        // (1 + Δt ∇·v*) factor: exactly the standard source times it.
        let b = hattori(RHO0, 1.01 * N0, N0, -20.0, DT);
        let s = standard(RHO0, 1.01 * N0, N0, DT, 1.0);
        assert!((b - s * (1.0 - 20.0 * DT)).abs() < 1e-9 * s.abs());
    }

    #[test]
    fn standard_raises_pressure_when_compressed() {
        assert!(standard(RHO0, 1.01 * N0, N0, DT, 1.0) < 0.0);
        assert!(standard(RHO0, 0.99 * N0, N0, DT, 1.0) > 0.0);
        assert!((standard(RHO0, 1.01 * N0, N0, DT, 0.5) * 2.0
            - standard(RHO0, 1.01 * N0, N0, DT, 1.0))
        .abs()
            < 1e-6);
    }

    #[test]
    fn mixed_raises_pressure_when_converging_or_compressed() {
        assert!(mixed(RHO0, N0, N0, -1.0, DT, 0.01) < 0.0);
        assert!(mixed(RHO0, N0, N0, 1.0, DT, 0.01) > 0.0);
        assert!(mixed(RHO0, 1.01 * N0, N0, 0.0, DT, 0.01) < 0.0);
    }
}
