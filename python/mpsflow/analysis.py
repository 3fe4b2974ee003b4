"""Post-processing of particle states: surge front, column height, hydrostatic errors."""

from __future__ import annotations

from collections import deque
from typing import Dict, Tuple

import numpy as np

FLUID = 0


def connected_bulk(positions: np.ndarray, link: float) -> np.ndarray:
    """Mask of the largest group of particles linked by distances below ``link``.

    Particles are binned in cells of side ``link``; a breadth-first search over the 3^d
    neighbouring cells labels the groups. Lone droplets and spray fall outside the bulk.
    """
    x = np.asarray(positions, dtype=float)
    n = len(x)
    if n == 0:
        return np.zeros(0, dtype=bool)
    cells = np.floor((x - x.min(axis=0)) / link).astype(np.int64)
    table: Dict[Tuple[int, ...], list] = {}
    for i, c in enumerate(map(tuple, cells)):
        table.setdefault(c, []).append(i)
    dim = x.shape[1]
    offsets = np.array(np.meshgrid(*[[-1, 0, 1]] * dim, indexing="ij")).reshape(dim, -1).T
    label = np.full(n, -1, dtype=np.int64)
    sizes = []
    link2 = link * link
    for start in range(n):
        if label[start] >= 0:
            continue
        lab = len(sizes)
        label[start] = lab
        queue = deque([start])
        size = 0
        while queue:
            i = queue.popleft()
            size += 1
            ci = cells[i]
            for off in offsets:
                for j in table.get(tuple(ci + off), ()):
                    if label[j] < 0 and np.sum((x[j] - x[i]) ** 2) < link2:
                        label[j] = lab
                        queue.append(j)
        sizes.append(size)
    return label == int(np.argmax(sizes))


def surge_front(positions: np.ndarray, kinds: np.ndarray, l0: float, axis: int = 0) -> float:
    """Largest coordinate along ``axis`` of fluid particles still connected to the bulk
    (links shorter than 1.5 l0), plus half a spacing: the edge of the particle's cell."""
    fluid = np.asarray(positions)[np.asarray(kinds) == FLUID]
    bulk = connected_bulk(fluid, 1.5 * l0)
    return float(fluid[bulk, axis].max() + 0.5 * l0)


def column_height(positions: np.ndarray, kinds: np.ndarray, l0: float, x_wall: float, axis_up: int = -1) -> float:
    """Height of the residual water column at the wall x = ``x_wall``: the top of the fluid
    particles of the bulk within one spacing of the wall, plus half a spacing."""
    fluid = np.asarray(positions)[np.asarray(kinds) == FLUID]
    bulk = fluid[connected_bulk(fluid, 1.5 * l0)]
    near = np.abs(bulk[:, 0] - (x_wall + 0.5 * l0)) < l0
    return float(bulk[near, axis_up].max() + 0.5 * l0) if near.any() else 0.0
