"""Probes evaluated on particle arrays (pure numpy, no engine needed).

* pressure at a point: MPS-weighted mean over fluid and wall particles within a stated
  averaging radius (:func:`pressure_at`);
* free-surface elevation on a vertical line at x (and y in 3D) (:func:`water_level_at`);
* force and moment on a wall group from the pressures of its wall particles
  (:func:`force_on_group`).

Probes on a moving wall group (``[[motion]]``): a pressure probe with ``group`` set rides
with the group, a water-level gauge with ``group`` set moves and tilts with it (and reads in
the group's frame), and a force probe's area vectors turn with it. Both take the group's rigid
placement x = R X + s (X the particle's position at t = 0) from where its particles are now
(:func:`group_placement`).
"""

from __future__ import annotations

from typing import List, Optional, Sequence, Tuple

import numpy as np

__all__ = [
    "rigid_fit",
    "group_placement",
    "moving_groups",
    "pressure_at",
    "water_level_at",
    "force_on_group",
    "probe_centre",
    "sample_pressure",
    "sample_water_level",
    "sample_forces",
    "force_columns",
]

FLUID, WALL = 0, 1

#: A group's particles off the fitted rigid placement by more than this (relative to the
#: group's size) do not move rigidly: an error, not a probe reading.
_RIGID_TOLERANCE = 1e-9

#: A rigid placement (R, s): x = R X + s, R a (dim, dim) rotation (det +1), s a (dim,) shift.
Placement = Tuple[np.ndarray, np.ndarray]


def rigid_fit(reference: np.ndarray, current: np.ndarray) -> Placement:
    """The rotation R (det R = +1) and shift s that best map ``reference`` onto ``current``
    (both (N, dim)) in least squares, min Σ |R X_k + s − x_k|² (Kabsch 1976, Acta Cryst. A32,
    922: R from the SVD of the cross-covariance of the centred point sets; its last singular
    direction flipped where that would give a reflection, Kabsch 1978, Acta Cryst. A34, 827;
    s = x̄ − R X̄).

    Points that moved rigidly give their R and s back to rounding: the fit has zero residual
    there, and its minimiser is unique as long as the points do not all lie on one line
    (in 3D) or at one point.
    """
    X = np.asarray(reference, dtype=float)
    x = np.asarray(current, dtype=float)
    Xc, xc = X.mean(axis=0), x.mean(axis=0)
    H = (X - Xc).T @ (x - xc)  # Σ (X − X̄)(x − x̄)ᵀ, (dim, dim)
    U, _, Vt = np.linalg.svd(H)
    flip = np.ones(X.shape[1])
    flip[-1] = np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0
    R = (Vt.T * flip) @ U.T
    return R, xc - R @ Xc


def moving_groups(case) -> set:
    """Names of the wall groups of ``case`` that have a ``[[motion]]``."""
    return {m["group"] for m in case.motions}


def group_placement(particles, positions: np.ndarray, group: str) -> Placement:
    """Rigid placement (R, s) of wall group ``group`` now: fitted (:func:`rigid_fit`) from its
    particles' initial positions (``particles``, the generated geometry, which is the engine's
    reference geometry) to their ``positions`` (the engine's current ones, same order).

    Taken from the particles rather than from the case's motion profiles: the engine places
    every particle of the group by the same rigid map, so the fit returns that map to rounding,
    at the very positions the pressures were computed on, with no second implementation of the
    profiles (ramps, Hermite tables) to keep in step with the engine. A group whose particles
    are off the fit by more than 1e-9 of its size (extent plus distance from the origin, at
    least 1 m) has not moved rigidly: ``ValueError``.
    """
    sel = particles.group == particles.group_index(group)
    X = particles.positions[sel]
    x = np.asarray(positions, dtype=float)[sel]
    R, s = rigid_fit(X, x)
    size = float(np.ptp(X, axis=0).max()) + float(np.abs(x).max())
    off = float(np.abs(X @ R.T + s - x).max())
    if off > _RIGID_TOLERANCE * max(size, 1.0):
        raise ValueError(
            f"wall group {group!r} has not moved rigidly: its particles are up to {off:.3g} m off "
            f"the best rigid placement of its initial geometry"
        )
    return R, s


def _placements(case, particles, positions, groups) -> dict:
    """{group: placement} of the moving groups among ``groups``."""
    wanted = sorted(set(g for g in groups if g is not None) & moving_groups(case))
    if wanted and (particles is None or positions is None):
        raise ValueError(
            f"probes on the moving wall group(s) {', '.join(wanted)} need the particles' initial "
            f"geometry and current positions"
        )
    return {g: group_placement(particles, positions, g) for g in wanted}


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


def probe_centre(probe, placements: dict) -> np.ndarray:
    """Where pressure probe ``probe`` is now: its ``position``, or, on a moving group, that
    point (given in the group's frame at t = 0) carried by the group's placement, R X + s."""
    placement = placements.get(probe.group)
    if placement is None:
        return probe.position
    R, s = placement
    return R @ probe.position + s


def sample_pressure(case, positions, pressure, kinds, particles=None) -> list:
    """Every pressure probe of ``case`` at its current centre (:func:`probe_centre`);
    ``particles`` (the generated geometry) is needed when a probe rides a moving group."""
    placements = _placements(case, particles, positions, [p.group for p in case.pressure_probes])
    return [
        pressure_at(positions, pressure, kinds, probe_centre(p, placements), p.radius)
        for p in case.pressure_probes
    ]


def sample_water_level(case, positions, kinds, particles=None) -> list:
    """Every water-level gauge of ``case``. A gauge on a moving group (``group`` set) is read
    in the group's frame at t = 0: the fluid positions are carried back by the inverse of the
    group's placement, X = Rᵀ (x − s), and the gauge's vertical line is taken there — so it
    moves and tilts with the group and gives the elevation above the tank's floor as a gauge
    mounted on the tank does. ``particles`` (the generated geometry) is needed for those."""
    floor = float(case.tank_min[-1])
    placements = _placements(case, particles, positions, [p.group for p in case.water_level_probes])
    out = []
    for p in case.water_level_probes:
        placement = placements.get(p.group)
        pos = positions
        if placement is not None:
            R, s = placement
            pos = (np.asarray(positions, dtype=float) - s) @ R  # rows: Rᵀ (x − s)
        out.append(water_level_at(pos, kinds, p.horizontal, p.radius, case.l0, floor))
    return out


def force_on_group(
    particles,
    pressure: np.ndarray,
    group: str,
    moment_about: Sequence[float],
    placement: Optional[Placement] = None,
    wall_face: Optional[Tuple[float, Sequence[float], float]] = None,
) -> Tuple[np.ndarray, np.ndarray]:
    """Force and moment of the fluid's pressure on wall group ``group``.

    The fluid pushes on the wall against the wall normal σ (σ points into the fluid), so with
    a_i the area vector of wall particle i's patch of the group's surface (pointing into the
    fluid; l0^(d−1) σ_i on a lattice-aligned face, see :mod:`mpsflow.geometry`):

        F = −Σ p_i a_i,   M_c = Σ ∫ (r − c) × (−p_i n dA) = −Σ p_i (b_i − c × a_i),

    b_i = Σ r × a over the patch, the pressure taken constant over each patch. Only wall
    particles count (dummy particles hold no surface). In 2D, F is per metre of depth [N/m]
    and M is its z component [N·m/m]. Returns ``(F (dim,), M (3,) in 3D or (1,) in 2D)``.

    ``placement`` (R, s) is where the group has moved, x = R X + s (:func:`group_placement`):
    each patch moves with it, so its area vector turns, a → R a, and its moment of area, from
    b = Σ X × a to Σ (R X + s) × R a = R b + s × R a ((R u) × (R v) = R (u × v) for a rotation;
    in 2D the z component b is unchanged by R, b → b + s × R a). The moment point c stays where
    it is given, in the fixed frame.

    ``wall_face`` (ρ0, g, δ): the wall particles sit δ behind the face they stand for (half a
    spacing on the generated walls), and the pressure there is what acts on the face: each
    p_i is taken to the face by the wall condition (1/ρ0) ∂p/∂σ = σ·g (Hattori et al.
    eq. (60)), p_face = max(p_i + ρ0 δ σ_i·g, 0) where p_i > 0 and 0 where p_i = 0 (a dry
    face, such as a lid above the water), σ_i = a_i/|a_i| (a moving wall's own acceleration
    is left out of this half-spacing step). Without it the particle pressures are used as
    they are (a floor force high by ρ0 g δ over the floor's area).
    """
    g = particles.group_index(group)
    sel = (particles.group == g) & (particles.kinds == WALL)
    p = np.asarray(pressure, dtype=float)[sel]
    a = particles.area[sel]
    b = particles.area_moment[sel]
    if placement is not None:
        R, s = placement
        a = a @ R.T
        if particles.dim == 3:
            b = b @ R.T + np.cross(s, a)
        else:
            b = b + (s[0] * a[:, 1] - s[1] * a[:, 0])
    if wall_face is not None:
        rho0, grav, depth = wall_face
        norm = np.linalg.norm(a, axis=1)
        sigma = a / np.where(norm > 0, norm, 1.0)[:, None]
        # a wall particle without pressure touches no water (its face is dry): it stays at 0
        p = np.where(p > 0.0, np.maximum(p + rho0 * depth * (sigma @ np.asarray(grav, dtype=float)), 0.0), 0.0)
    c = np.asarray(moment_about, dtype=float)
    force = -(p[:, None] * a).sum(axis=0)
    if particles.dim == 3:
        arm = b - np.cross(c, a)
        moment = -(p[:, None] * arm).sum(axis=0)
    else:
        arm = b - (c[0] * a[:, 1] - c[1] * a[:, 0])
        moment = np.array([-(p * arm).sum()])
    return force, moment


def force_columns(case) -> List[str]:
    """Column names of ``probes/force.csv`` after ``time``: per probe F then M components."""
    comps = ["Fx", "Fy", "Fz", "Mx", "My", "Mz"] if case.dim == 3 else ["Fx", "Fy", "Mz"]
    return [f"{p.name}_{c}" for p in case.force_probes for c in comps]


def sample_forces(case, particles, pressure, positions=None) -> list:
    """Every force probe of ``case``: its force then moment components, flat, in the order of
    :func:`force_columns`. ``positions`` (the particles' current ones) is needed when a probe's
    group moves."""
    placements = _placements(case, particles, positions, [p.group for p in case.force_probes])
    out: list = []
    for pr in case.force_probes:
        f, m = force_on_group(
            particles, pressure, pr.group, pr.moment_about, placements.get(pr.group),
            wall_face=(case.rho0, case.gravity, 0.5 * case.l0),
        )
        out += [float(x) for x in f] + [float(x) for x in m]
    return out
