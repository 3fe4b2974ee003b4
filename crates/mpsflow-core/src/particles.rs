//! Particle storage: one array per field (structure of arrays).

use crate::vector::Vector;

/// Particle kinds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Kind {
    /// Moves with the flow; an unknown of the PPE unless on the free surface.
    Fluid = 0,
    /// Fixed, non-slip wall layer; an unknown of the PPE (its pressure is the wall pressure).
    Wall = 1,
    /// Fixed outer wall layers: they count in the number density, never an unknown of the PPE.
    Dummy = 2,
}

impl Kind {
    pub fn from_u8(v: u8) -> Option<Kind> {
        match v {
            0 => Some(Kind::Fluid),
            1 => Some(Kind::Wall),
            2 => Some(Kind::Dummy),
            _ => None,
        }
    }
    /// Fluid and wall particles carry a pressure that the PPE solves for.
    #[inline(always)]
    pub fn has_pressure(self) -> bool {
        self != Kind::Dummy
    }
}

#[derive(Clone, Debug, Default)]
pub struct Particles<const D: usize> {
    pub position: Vec<Vector<D>>,
    pub velocity: Vec<Vector<D>>,
    pub kind: Vec<Kind>,
    /// Inward wall normal σ (zero for fluid particles).
    pub normal: Vec<Vector<D>>,
    pub pressure: Vec<f64>,
    /// Number density n* at the temporal positions of the last step.
    pub number_density: Vec<f64>,
    /// Free-surface flag of the last step (Dirichlet p = 0).
    pub free_surface: Vec<bool>,
}

impl<const D: usize> Particles<D> {
    pub fn len(&self) -> usize {
        self.position.len()
    }
    pub fn is_empty(&self) -> bool {
        self.position.is_empty()
    }
    pub fn count(&self, kind: Kind) -> usize {
        self.kind.iter().filter(|&&k| k == kind).count()
    }
}
