//! Collision model (Koshizuka & Oka 1996, as in MPS-style codes): a fluid particle i closer than
//! the collision distance to a neighbour j and approaching it, (v_i − v_j)·e_ij > 0 with
//! e_ij = r_ij/|r_ij|, loses the normal relative momentum with restitution e:
//! Δv_i = −f (1 + e) ((v_i − v_j)·e_ij) e_ij, f = 1/2 for a fluid neighbour (equal masses,
//! momentum conserved pairwise), f = 1 for a fixed wall or dummy neighbour.
//! The corrections are computed from the uncorrected velocities (Jacobi form: parallel and
//! independent of particle order), then applied to v* and to the temporal positions y.

use crate::neighbours::NeighbourList;
use crate::params::CollisionModel;
use crate::particles::Kind;
use crate::vector::{dot, norm2, sub, Vector};
use rayon::prelude::*;

pub fn velocity_corrections<const D: usize>(
    y: &[Vector<D>],
    v: &[Vector<D>],
    kind: &[Kind],
    nl: &NeighbourList<D>,
    model: &CollisionModel,
    out: &mut [Vector<D>],
) {
    let d2 = model.distance * model.distance;
    out.par_iter_mut().enumerate().for_each(|(i, dv)| {
        *dv = [0.0; D];
        if kind[i] != Kind::Fluid {
            return;
        }
        let yi = &y[i];
        for (j, yj) in nl.with_positions(i, y) {
            let r = sub(yj, yi);
            let r2 = norm2(&r);
            if r2 >= d2 || r2 == 0.0 {
                continue;
            }
            let inv = 1.0 / r2.sqrt();
            let e = r.map(|c| c * inv);
            let vn = dot(&sub(&v[i], &v[j]), &e);
            if vn > 0.0 {
                let share = if kind[j] == Kind::Fluid { 0.5 } else { 1.0 };
                let f = share * (1.0 + model.restitution) * vn;
                for k in 0..D {
                    dv[k] -= f * e[k];
                }
            }
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn head_on_pair_conserves_momentum_and_loses_energy() {
        let y = vec![[0.0, 0.0], [0.004, 0.0]];
        let v = vec![[1.0, 0.3], [-1.0, 0.0]];
        let kind = vec![Kind::Fluid, Kind::Fluid];
        let mut nl = NeighbourList::<2>::new([-0.1; 2], [0.1; 2], 0.021);
        nl.build(&y);
        let m = CollisionModel { distance: 0.005, restitution: 0.2 };
        let mut dv = vec![[0.0; 2]; 2];
        velocity_corrections(&y, &v, &kind, &nl, &m, &mut dv);
        let after: Vec<[f64; 2]> = (0..2).map(|i| [v[i][0] + dv[i][0], v[i][1] + dv[i][1]]).collect();
        // momentum conserved
        assert!((after[0][0] + after[1][0] - (v[0][0] + v[1][0])).abs() < 1e-14);
        // relative normal velocity reversed and scaled by restitution: -e * 2
        assert!(((after[1][0] - after[0][0]) - 0.2 * 2.0).abs() < 1e-14);
        // tangential velocity untouched
        assert_eq!(after[0][1], 0.3);
    }

    #[test]
    fn separating_pair_and_wall_neighbour() {
        let y = vec![[0.0, 0.0], [0.004, 0.0]];
        let kind = vec![Kind::Fluid, Kind::Wall];
        let mut nl = NeighbourList::<2>::new([-0.1; 2], [0.1; 2], 0.021);
        nl.build(&y);
        let m = CollisionModel { distance: 0.005, restitution: 0.0 };
        let mut dv = vec![[0.0; 2]; 2];
        velocity_corrections(&y, &[[-1.0, 0.0], [0.0, 0.0]], &kind, &nl, &m, &mut dv);
        assert_eq!(dv[0], [0.0, 0.0], "separating: no correction");
        velocity_corrections(&y, &[[1.0, 0.0], [0.0, 0.0]], &kind, &nl, &m, &mut dv);
        assert_eq!(dv[0], [-1.0, 0.0], "fully inelastic against a wall: normal velocity removed");
        assert_eq!(dv[1], [0.0, 0.0], "wall does not move");
    }
}
