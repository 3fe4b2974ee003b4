"""Probes evaluated on particle arrays (pure numpy, no engine needed)."""

from __future__ import annotations

from typing import Optional, Sequence

import numpy as np

__all__ = ["pressure_at", "water_level_at", "sample_pressure", "sample_water_level"]

FLUID, WALL = 0, 1


def pressure_at(
    positions: np.ndarray,
    pressure: np.ndarray,
    kinds: np.ndarray,
    center: Sequence[float],
    radius: float,
) -> float:
    """MPS-weighted mean pressure Σ w p / Σ w of fluid and wall particles within ``radius``.

    w = radius / r − 1, with r guarded below by ε = 1e-9·radius so a particle exactly at the
    centre gets a large but finite weight. Returns 0.0 when no particle is within the radius
    (the probe is in air).
    """
    c = np.asarray(center, dtype=float)
    # bounding-box prefilter: cheap comparisons before any square root
    box = np.all(np.abs(positions - c) <= radius, axis=1) & ((kinds == FLUID) | (kinds == WALL))
    if not np.any(box):
        return 0.0
    d = positions[box] - c
    r = np.sqrt(np.einsum("ij,ij->i", d, d))
    near = r < radius
    if not np.any(near):
        return 0.0
    r = np.maximum(r[near], 1e-9 * radius)
    w = radius / r - 1.0
    sw = float(w.sum())
    if sw <= 0.0:
        return 0.0
    return float(np.dot(w, pressure[box][near]) / sw)


def water_level_at(
    positions: np.ndarray,
    kinds: np.ndarray,
    horizontal: Sequence[float],
    radius: float,
    l0: float,
    floor: float,
) -> float:
    """Top of the highest fluid particle within ``radius`` horizontally of the probe line:
    max(height) + 0.5 l0, or ``floor`` when there is no fluid particle there."""
    h = np.asarray(horizontal, dtype=float)
    nh = h.shape[0]
    fl = kinds == FLUID
    xy = positions[:, :nh]
    box = fl & np.all(np.abs(xy - h) <= radius, axis=1)
    if not np.any(box):
        return float(floor)
    d = xy[box] - h
    near = np.einsum("ij,ij->i", d, d) <= radius * radius
    if not np.any(near):
        return float(floor)
    return float(positions[box][near, -1].max() + 0.5 * l0)


def sample_pressure(case, positions, pressure, kinds) -> list:
    return [pressure_at(positions, pressure, kinds, p.position, p.radius) for p in case.pressure_probes]


def sample_water_level(case, positions, kinds) -> list:
    floor = float(case.tank_min[-1])
    return [
        water_level_at(positions, kinds, p.horizontal, p.radius, case.l0, floor)
        for p in case.water_level_probes
    ]
