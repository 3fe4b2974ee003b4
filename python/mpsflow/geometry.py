"""Particle generation on the l0 lattice: fluid blocks, wall and dummy layers.

The lattice has spacing ``l0`` and is aligned to the tank's min corner: particle centres sit
at ``tank_min + (i + 0.5) l0``. The tank is rounded to whole cells. Outside the tank, the
first layer of cells is **wall** (kind 1) and the next ``k = floor(max_radius / l0)`` layers
are **dummy** (kind 2), so that every wall particle has a full neighbourhood within the
largest influence radius. The top is open unless the tank has a lid; then the side walls
rise to the tank's top.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Dict, Iterable, Optional, Sequence

import numpy as np

from .case import Case

__all__ = [
    "FLUID",
    "WALL",
    "DUMMY",
    "Particles",
    "generate",
    "fluid_cells",
    "wall_cells",
    "lattice_offsets",
    "lattice_n0",
    "lattice_lambda",
]

FLUID, WALL, DUMMY = 0, 1, 2
KIND_NAMES = {FLUID: "fluid", WALL: "wall", DUMMY: "dummy"}


@dataclass
class Particles:
    """Initial particle arrays: fluid first, then wall, then dummy."""

    positions: np.ndarray  # (N, dim) float64
    velocities: np.ndarray  # (N, dim) float64
    kinds: np.ndarray  # (N,) uint8
    normals: np.ndarray  # (N, dim) float64, inward wall normal (zeros for fluid)

    @property
    def n(self) -> int:
        return int(self.kinds.shape[0])

    @property
    def dim(self) -> int:
        return int(self.positions.shape[1])

    def counts(self) -> Dict[str, int]:
        c = np.bincount(self.kinds, minlength=3)
        return {"fluid": int(c[0]), "wall": int(c[1]), "dummy": int(c[2]), "total": self.n}


def fluid_cells(case: Case) -> np.ndarray:
    """Integer lattice indices (M, dim) of the fluid cells, blocks merged, in first-seen order."""
    l0 = case.l0
    ncell = case.lattice_cells
    blocks = []
    for f in case.fluids:
        lo = np.clip(np.rint((f.min - case.tank_min) / l0).astype(np.int64), 0, ncell)
        hi = np.clip(np.rint((f.max - case.tank_min) / l0).astype(np.int64), 0, ncell)
        if np.any(hi <= lo):
            blocks.append(np.empty((0, case.dim), np.int64))
            continue
        axes = [np.arange(a, b) for a, b in zip(lo, hi)]
        # last axis fastest would be C order; keep x fastest for readable output (x, then y, ...)
        grids = np.meshgrid(*axes, indexing="ij")
        blocks.append(np.stack([g.ravel(order="F") for g in grids], axis=1))
    idx = np.concatenate(blocks, axis=0) if blocks else np.empty((0, case.dim), np.int64)
    return _unique_rows_stable(idx)



def _unique_rows_stable(idx: np.ndarray) -> np.ndarray:
    if idx.shape[0] == 0:
        return idx
    _, first = np.unique(idx, axis=0, return_index=True)
    return idx[np.sort(first)]


def wall_cells(ncell: Sequence[int], layers: int, lid: bool):
    """Shell cells of the box of ``ncell`` cells: indices, layer number (1 = wall) and the
    number-of-faces-outside sum of inward unit normals (unnormalised)."""
    ncell = np.asarray(ncell, dtype=np.int64)
    dim = ncell.shape[0]
    t = layers + 1
    axes = []
    for a in range(dim):
        top = ncell[a] + t if (a < dim - 1 or lid) else ncell[a]
        axes.append(np.arange(-t, top, dtype=np.int64))
    grids = np.meshgrid(*axes, indexing="ij")
    idx = np.stack([g.ravel(order="F") for g in grids], axis=1)
    below = idx < 0
    above = idx >= ncell[None, :]
    dist = np.where(below, -idx, np.where(above, idx - ncell[None, :] + 1, 0))
    layer = dist.max(axis=1)
    keep = layer > 0
    idx, layer, below, above = idx[keep], layer[keep], below[keep], above[keep]
    normal = below.astype(np.float64) - above.astype(np.float64)
    return idx, layer, normal


#: Memory per particle of a run, an upper estimate (measured: about 2 KB per particle in 2D
#: and 3D for the whole process, engine and Python; BENCHMARKS.md), doubled for margin.
BYTES_PER_PARTICLE = 4096


def estimate_particles(case: Case) -> int:
    """An upper bound of the particle count of ``case`` without building anything: the fluid
    blocks' cells plus the full shell of wall and dummy layers around the tank."""
    cells = np.asarray(case.lattice_cells, dtype=np.float64)
    fluid = 0.0
    for f in case.fluids:
        fluid += float(np.prod(np.maximum(np.rint((f.max - f.min) / case.l0), 0.0)))
    layers = case.dummy_layers + 1
    shell = float(np.prod(cells + 2 * layers) - np.prod(cells))
    return int(min(fluid, float(np.prod(cells))) + shell)


def check_memory(case: Case, available: Optional[int] = None) -> None:
    """Refuse, before allocating, a case whose estimated memory exceeds what the machine has."""
    from .case import CaseError

    if available is None:
        available = _available_memory()
    if available is None:
        return
    n = estimate_particles(case)
    need = n * BYTES_PER_PARTICLE
    if need > available:
        raise CaseError(
            f"numerics.l0 = {case.l0:g} m gives about {n:,} particles, an estimated "
            f"{need / 2**30:.1f} GiB ({BYTES_PER_PARTICLE} B per particle), more than the "
            f"{available / 2**30:.1f} GiB available: use a larger l0 or a smaller domain"
        )


def _available_memory() -> Optional[int]:
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        return None
    return None


def generate(case: Case) -> Particles:
    """Fluid, wall and dummy particles of ``case``."""
    dim, l0 = case.dim, case.l0
    origin = case.tank_min
    fidx = fluid_cells(case)
    fpos = origin + (fidx + 0.5) * l0
    fvel = np.zeros_like(fpos)
    # velocity of the first block that holds the cell
    assigned = np.zeros(fidx.shape[0], bool)
    for f in case.fluids:
        lo = np.rint((f.min - origin) / l0)
        hi = np.rint((f.max - origin) / l0)
        inside = np.all((fidx >= lo) & (fidx < hi), axis=1) & ~assigned
        fvel[inside] = f.velocity
        assigned |= inside

    widx, layer, wnorm = wall_cells(case.lattice_cells, case.dummy_layers, case.lid)
    wpos = origin + (widx + 0.5) * l0
    wnorm = wnorm / np.linalg.norm(wnorm, axis=1, keepdims=True)
    is_wall = layer == 1
    order = np.concatenate([np.nonzero(is_wall)[0], np.nonzero(~is_wall)[0]])
    wpos, wnorm, layer = wpos[order], wnorm[order], layer[order]
    wkind = np.where(layer == 1, WALL, DUMMY).astype(np.uint8)

    positions = np.ascontiguousarray(np.concatenate([fpos, wpos], axis=0), dtype=np.float64)
    velocities = np.ascontiguousarray(np.concatenate([fvel, np.zeros_like(wpos)], axis=0), dtype=np.float64)
    kinds = np.concatenate([np.zeros(fpos.shape[0], np.uint8), wkind])
    normals = np.ascontiguousarray(np.concatenate([np.zeros_like(fpos), wnorm], axis=0), dtype=np.float64)
    return Particles(positions, velocities, kinds, normals)


# --------------------------------------------------------------------------- lattice constants
def lattice_offsets(dim: int, radius_in_l0: float) -> np.ndarray:
    """Integer offsets j != 0 of a perfect lattice with |j| < radius (in units of l0)."""
    r = int(math.ceil(radius_in_l0))
    axes = [np.arange(-r, r + 1)] * dim
    grid = np.stack([g.ravel() for g in np.meshgrid(*axes, indexing="ij")], axis=1)
    d = np.sqrt((grid.astype(float) ** 2).sum(axis=1))
    return grid[(d > 0) & (d < radius_in_l0)]


def lattice_n0(dim: int, l0: float, re: float) -> float:
    """Particle number density n0 = Σ (re/r − 1) of a perfect lattice point."""
    off = lattice_offsets(dim, re / l0) * l0
    r = np.sqrt((off**2).sum(axis=1))
    return float(np.sum(re / r - 1.0))


def lattice_lambda(dim: int, l0: float, re: float) -> float:
    """Laplacian coefficient λ = Σ r² w / Σ w of a perfect lattice point."""
    off = lattice_offsets(dim, re / l0) * l0
    r = np.sqrt((off**2).sum(axis=1))
    w = re / r - 1.0
    return float(np.sum(r * r * w) / np.sum(w))
