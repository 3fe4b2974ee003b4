//! Particle storage: one array per field (structure of arrays).

use crate::vector::Vector;

/// Particle kinds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
#[repr(u8)]
pub enum Kind {
    #[default]
    /// Moves with the flow; an unknown of the PPE unless on the free surface.
    Fluid = 0,
    /// Fixed, non-slip wall layer; an unknown of the PPE (its pressure is the wall pressure).
    Wall = 1,
    /// Fixed outer wall layers: they count in the number density, never an unknown of the PPE.
    Dummy = 2,
    /// A fluid particle that left the domain (`on_escape = remove`): frozen outside the
    /// domain box, out of every operator.
    Removed = 3,
}

impl Kind {
    pub fn from_u8(v: u8) -> Option<Kind> {
        match v {
            0 => Some(Kind::Fluid),
            1 => Some(Kind::Wall),
            2 => Some(Kind::Dummy),
            3 => Some(Kind::Removed),
            _ => None,
        }
    }
    /// Fluid and wall particles carry a pressure that the PPE solves for.
    #[inline(always)]
    pub fn has_pressure(self) -> bool {
        matches!(self, Kind::Fluid | Kind::Wall)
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
    /// Index of each particle in the input arrays: the engine reorders particles by cell for
    /// memory locality, and every output goes back to the input order through `id`.
    pub id: Vec<u32>,
    /// Wall group of each particle ([`NO_GROUP`] for fluid and ungrouped walls): the
    /// prescribed motions ([`crate::motion::RigidMotion`]) move groups.
    pub group: Vec<u32>,
    /// Initial position and normal, from which a moving group's particles are placed.
    pub reference_position: Vec<Vector<D>>,
    pub reference_normal: Vec<Vector<D>>,
    /// Acceleration of wall and dummy particles (zero unless their group moves); enters the
    /// Neumann wall condition σ·(g − a).
    pub acceleration: Vec<Vector<D>>,
}

/// `group` of a particle that belongs to no wall group.
pub const NO_GROUP: u32 = u32::MAX;

impl<const D: usize> Particles<D> {
    /// Heap bytes of the particle fields.
    pub fn heap_bytes(&self) -> usize {
        use crate::csr::vec_bytes;
        vec_bytes(&self.position) + vec_bytes(&self.velocity) + vec_bytes(&self.kind) + vec_bytes(&self.normal)
            + vec_bytes(&self.pressure) + vec_bytes(&self.number_density) + vec_bytes(&self.free_surface)
            + vec_bytes(&self.id) + vec_bytes(&self.group) + vec_bytes(&self.reference_position)
            + vec_bytes(&self.reference_normal) + vec_bytes(&self.acceleration)
    }

    pub fn len(&self) -> usize {
        self.position.len()
    }
    pub fn is_empty(&self) -> bool {
        self.position.is_empty()
    }
    pub fn count(&self, kind: Kind) -> usize {
        self.kind.iter().filter(|&&k| k == kind).count()
    }

    /// A copy of `field` in the input order of the particles.
    pub fn in_input_order<T: Copy + Default>(&self, field: &[T]) -> Vec<T> {
        let mut out = vec![T::default(); field.len()];
        for (i, &v) in field.iter().enumerate() {
            out[self.id[i] as usize] = v;
        }
        out
    }

    /// Reorders every per-particle array: new slot k holds old particle `order[k]`.
    /// `scratch` holds the buffers reused between calls.
    pub fn permute(&mut self, order: &[u32], scratch: &mut PermuteScratch<D>) {
        fn apply<T: Copy>(v: &mut Vec<T>, order: &[u32], buf: &mut Vec<T>) {
            buf.clear();
            buf.extend(order.iter().map(|&o| v[o as usize]));
            std::mem::swap(v, buf);
        }
        apply(&mut self.position, order, &mut scratch.vectors);
        apply(&mut self.velocity, order, &mut scratch.vectors);
        apply(&mut self.normal, order, &mut scratch.vectors);
        apply(&mut self.kind, order, &mut scratch.kinds);
        apply(&mut self.pressure, order, &mut scratch.scalars);
        apply(&mut self.number_density, order, &mut scratch.scalars);
        apply(&mut self.free_surface, order, &mut scratch.flags);
        apply(&mut self.id, order, &mut scratch.ids);
        apply(&mut self.group, order, &mut scratch.ids);
        apply(&mut self.reference_position, order, &mut scratch.vectors);
        apply(&mut self.reference_normal, order, &mut scratch.vectors);
        apply(&mut self.acceleration, order, &mut scratch.vectors);
    }
}

/// Buffers of [`Particles::permute`].
#[derive(Clone, Debug, Default)]
pub struct PermuteScratch<const D: usize> {
    vectors: Vec<Vector<D>>,
    scalars: Vec<f64>,
    kinds: Vec<Kind>,
    flags: Vec<bool>,
    ids: Vec<u32>,
}

impl<const D: usize> PermuteScratch<D> {
    /// Heap bytes of the buffers.
    pub fn heap_bytes(&self) -> usize {
        use crate::csr::vec_bytes;
        vec_bytes(&self.vectors) + vec_bytes(&self.scalars) + vec_bytes(&self.kinds) + vec_bytes(&self.flags)
            + vec_bytes(&self.ids)
    }
}
