//! Ownership of space by ranks: slabs along one axis, cut between columns of a fixed width so
//! that each slab holds about the same number of particles. Pure arithmetic, no communication:
//! [`super::Subdomain`] (feature `mpi`) feeds it the global counts.

/// Halo width of the distributed step, in metres: `HALO_PASSES · (re_max + skin)`.
///
/// The halo is exchanged once at the start of a step (positions x, velocities, kinds) and the
/// rank then computes every particle it holds. An owned particle's PPE row reads three chained
/// passes over neighbour lists (engine/step.rs): its row reads whether each neighbour within
/// re_lap is an unknown (1), which under a Dirichlet free surface comes from that neighbour's
/// number density n* at the temporal positions y, read over re_n (2), and those y come from
/// the predictor's ∇²v over re_lap and the collisions (3). Each link is at most re_max, widened
/// by the skin, which bounds how far two particles approach each other within a step (the
/// neighbour lists' own reuse criterion: engine/mod.rs, `SKIN`). The pressure after the solve
/// and the corrected positions (for the shifting) need their neighbours one link away, a
/// second exchange of the same halo. Measured (examples/mpi_check.rs): one link changes the
/// owned rows, two give them to rounding on the dam breaks; the third covers a neighbour whose
/// density sits at the surface threshold, where the viscous term of (3) can flip its status.
pub const HALO_PASSES: f64 = 3.0;

/// [`HALO_PASSES`] · (re_max + skin).
pub fn halo_width(re_max: f64, skin: f64) -> f64 {
    HALO_PASSES * (re_max + skin)
}

/// The axis along which `lo..hi` is longest (the first of equal ones).
pub fn longest_axis<const D: usize>(lo: &[f64; D], hi: &[f64; D]) -> usize {
    (0..D).fold(0, |best, k| if hi[k] - lo[k] > hi[best] - lo[best] { k } else { best })
}

/// max / mean of the particle counts of the ranks (1 when balanced; 1 also when there is no
/// particle at all).
pub fn imbalance(counts: &[u64]) -> f64 {
    let total: u64 = counts.iter().sum();
    if total == 0 {
        return 1.0;
    }
    let max = counts.iter().copied().max().unwrap_or(0);
    max as f64 * counts.len() as f64 / total as f64
}

/// Rank r owns the coordinates `cuts[r] <= x < cuts[r + 1]` along `axis`; the first cut is
/// −∞ and the last +∞, so that every position has an owner.
#[derive(Clone, Debug, PartialEq)]
pub struct Slabs {
    pub axis: usize,
    pub cuts: Vec<f64>,
}

impl Slabs {
    /// One rank owns everything.
    pub fn whole(axis: usize) -> Self {
        Slabs { axis, cuts: vec![f64::NEG_INFINITY, f64::INFINITY] }
    }

    pub fn ranks(&self) -> usize {
        self.cuts.len() - 1
    }

    /// The rank owning coordinate `x` along the axis.
    pub fn owner(&self, x: f64) -> usize {
        // the number of inner cuts at or below x
        self.cuts[1..self.cuts.len() - 1].partition_point(|&c| c <= x)
    }

    /// The ranks other than `owner` whose slab lies within `width` of `x` along the axis: those
    /// that hold a particle at `x` in their halo (`cuts[s] − width <= x < cuts[s + 1] + width`).
    pub fn halo_ranks(&self, x: f64, width: f64, owner: usize) -> impl Iterator<Item = usize> + '_ {
        (0..self.ranks()).filter(move |&s| s != owner && self.cuts[s] - width <= x && x < self.cuts[s + 1] + width)
    }

    /// Slabs over `counts.len()` columns of width `column` from `origin` along `axis`
    /// (`counts[k]` particles with `origin + k·column <= x < origin + (k+1)·column`), cut at
    /// the column boundaries whose running total is nearest to r/ranks of the total: each
    /// slab then differs from the mean by at most the largest column's count.
    pub fn balanced(axis: usize, origin: f64, column: f64, counts: &[u64], ranks: usize) -> Self {
        assert!(ranks > 0 && column > 0.0);
        let total: u64 = counts.iter().sum();
        let mut below = Vec::with_capacity(counts.len() + 1);
        below.push(0u64);
        for &c in counts {
            below.push(below.last().unwrap() + c);
        }
        let mut cuts = Vec::with_capacity(ranks + 1);
        cuts.push(f64::NEG_INFINITY);
        let mut k = 0;
        for r in 1..ranks {
            let target = total as f64 * r as f64 / ranks as f64;
            while k < counts.len() && (below[k + 1] as f64) < target {
                k += 1;
            }
            // below[k] < target <= below[k + 1] (or the end): take the nearer boundary
            let up = (k + 1).min(counts.len());
            let at = if (below[up] as f64 - target) < (target - below[k] as f64) { up } else { k };
            cuts.push(origin + at as f64 * column);
        }
        cuts.push(f64::INFINITY);
        Slabs { axis, cuts }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_coordinate_has_the_owner_of_its_slab() {
        let s = Slabs { axis: 0, cuts: vec![f64::NEG_INFINITY, 1.0, 2.0, f64::INFINITY] };
        assert_eq!(s.ranks(), 3);
        for (x, r) in [(-5.0, 0), (0.999, 0), (1.0, 1), (1.5, 1), (2.0, 2), (9.0, 2)] {
            assert_eq!(s.owner(x), r, "x = {x}");
        }
        assert_eq!(Slabs::whole(1).owner(-1e300), 0);
    }

    /// A coordinate at distance d from a slab is in that slab's halo exactly when d <= width
    /// below it or d < width above it (the slab's own half-open convention).
    #[test]
    fn halo_ranks_are_the_slabs_within_the_width() {
        let s = Slabs { axis: 0, cuts: vec![f64::NEG_INFINITY, 1.0, 1.2, 3.0, f64::INFINITY] };
        let of = |x: f64| s.halo_ranks(x, 0.5, s.owner(x)).collect::<Vec<_>>();
        assert_eq!(of(0.4), Vec::<usize>::new());
        assert_eq!(of(0.5), vec![1]);
        assert_eq!(of(0.8), vec![1, 2]); // slab 1 is thinner than the width: 2 is near too
        assert_eq!(of(1.1), vec![0, 2]);
        assert_eq!(of(2.6), vec![3]);
        assert_eq!(of(3.2), vec![2]);
        assert_eq!(of(3.7), Vec::<usize>::new());
    }

    /// Balanced slabs of an uneven histogram hold the mean to within the largest column.
    #[test]
    fn balanced_slabs_hold_the_mean_to_one_column() {
        let counts: Vec<u64> = (0..200u64).map(|k| (k * 37 % 23) + if k < 40 { 60 } else { 0 }).collect();
        let largest = *counts.iter().max().unwrap() as f64;
        let total: u64 = counts.iter().sum();
        for ranks in 1..=7 {
            let s = Slabs::balanced(0, -1.0, 0.01, &counts, ranks);
            assert_eq!(s.ranks(), ranks);
            let mut per_rank = vec![0u64; ranks];
            for (k, &c) in counts.iter().enumerate() {
                per_rank[s.owner(-1.0 + (k as f64 + 0.5) * 0.01)] += c;
            }
            assert_eq!(per_rank.iter().sum::<u64>(), total);
            let mean = total as f64 / ranks as f64;
            for (r, &c) in per_rank.iter().enumerate() {
                assert!((c as f64 - mean).abs() <= largest, "{ranks} ranks: rank {r} holds {c}, mean {mean}");
            }
            assert!(s.cuts.windows(2).all(|w| w[0] <= w[1]), "{:?}", s.cuts);
        }
    }

    #[test]
    fn imbalance_is_max_over_mean() {
        assert_eq!(imbalance(&[10, 10, 10]), 1.0);
        assert!((imbalance(&[30, 0, 0]) - 3.0).abs() < 1e-12);
        assert_eq!(imbalance(&[0, 0]), 1.0);
        assert_eq!(longest_axis(&[0.0, 0.0, 0.0], &[1.0, 3.0, 3.0]), 1);
    }
}
