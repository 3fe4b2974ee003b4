"""Probes evaluated on particle arrays (pure numpy, no engine needed).

* pressure at a point: MPS-weighted mean over fluid and wall particles within a stated
  averaging radius (:func:`pressure_at`), or its mean over a sensor's face
  (:func:`pressure_over_face`);
* free-surface elevation on a vertical line at x (and y in 3D) (:func:`water_level_at`);
* force and moment on a wall group from the pressures of its wall particles
  (:func:`force_on_group`).

Probes on a moving wall group (``[[motion]]``): a pressure probe with ``group`` set rides
with the group, a water-level gauge with ``group`` set moves and tilts with it (and reads in
the group's frame), and a force probe's area vectors turn with it. Both take the group's rigid
placement x = R X + s (X the particle's position at t = 0) from where its particles are now
(:func:`group_placement`).

In a run the engine reads the same probes itself at the end of every step (the Rust module
``mpsflow_core::probes``, fed by :func:`engine_probe_spec`), with the same definitions and the
placement of its prescribed motion; the functions here serve saved frames, analysis and the
check that both agree.
"""

from __future__ import annotations

from typing import List, Optional, Sequence, Tuple

import math

import numpy as np

__all__ = [
    "rigid_fit",
    "group_placement",
    "moving_groups",
    "pressure_at",
    "pressure_over_face",
    "ProbeSampler",
    "water_level_at",
    "force_on_group",
    "probe_centre",
    "sample_pressure",
    "sample_water_level",
    "sample_forces",
    "force_columns",
    "engine_probe_spec",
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
    return float(pressure_over_face(positions, pressure, kinds, c, c[None, :] * 0.0, radius))


def pressure_over_face(
    positions: np.ndarray,
    pressure: np.ndarray,
    kinds: np.ndarray,
    center: np.ndarray,
    offsets: np.ndarray,
    radius: float,
) -> float:
    """The mean over the points ``center + offsets`` ((k, dim): a sensor's face, see
    :func:`mpsflow.case.sensor_face_offsets`) of the estimate of :func:`pressure_at` at each
    point, a point in air counting as 0: what a transducer of that face reads, the mean
    pressure over its area. The particles are filtered once for all points, by the box around
    them widened by ``radius``."""
    pts = np.asarray(center, dtype=float)[None, :] + np.asarray(offsets, dtype=float)
    lo, hi = pts.min(axis=0) - radius, pts.max(axis=0) + radius
    # the box, first along x alone (one pass over a contiguous column), then the few left
    x = np.ascontiguousarray(positions[:, 0])
    near = np.flatnonzero((x >= lo[0]) & (x <= hi[0]))
    cand = positions[near]
    k = kinds[near]
    keep = np.all((cand >= lo) & (cand <= hi), axis=1) & ((k == FLUID) | (k == WALL))
    if not np.any(keep):
        return 0.0
    box = near[keep]
    d = positions[box][None, :, :] - pts[:, None, :]  # (k points, m particles, dim)
    r = np.sqrt(np.einsum("kmd,kmd->km", d, d))
    w = np.where(r < radius, radius / np.maximum(r, 1e-9 * radius) - 1.0, 0.0)
    sw = w.sum(axis=1)
    pw = w @ pressure[box]
    per_point = np.where(sw > 0.0, pw / np.where(sw > 0.0, sw, 1.0), 0.0)
    return float(per_point.mean())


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


def probe_face_offsets(probe, placements: dict) -> np.ndarray:
    """The points of a sensor's face relative to its centre, now: turned by the group's
    rotation R on a moving group."""
    offsets = probe.offsets if probe.offsets is not None else np.zeros((1, len(probe.position)))
    placement = placements.get(probe.group)
    return offsets if placement is None else offsets @ placement[0].T


def sample_pressure(case, positions, pressure, kinds, particles=None) -> list:
    """Every pressure probe of ``case`` at its current centre (:func:`probe_centre`), over its
    sensor face where it has one (:func:`pressure_over_face`); ``particles`` (the generated
    geometry) is needed when a probe rides a moving group."""
    placements = _placements(case, particles, positions, [p.group for p in case.pressure_probes])
    return [
        pressure_over_face(
            positions, pressure, kinds, probe_centre(p, placements), probe_face_offsets(p, placements), p.radius
        )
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


def engine_probe_spec(case, particles) -> dict:
    """The probes of ``case`` as the engine takes them (``Engine.set_probes``): numpy arrays of
    the pressure probes (centres, radii, wall group index or −1, their faces' points one probe
    after the other), the water-level gauges (lines, radii, groups) and the floor, the force
    probes (groups, moment points) and the wall surface of ``particles`` (the generated
    geometry: area vectors and moments of area, input order), with the depth of the wall
    particles behind their face, 0.5 l0 (as :func:`sample_forces`)."""
    dim = case.dim

    def group(name) -> int:
        return -1 if name is None else int(particles.group_index(name))

    pp, wl, fp = case.pressure_probes, case.water_level_probes, case.force_probes
    faces = [p.offsets if p.offsets is not None else np.zeros((1, dim)) for p in pp]
    n = particles.n
    return {
        "pressure_positions": np.array([p.position for p in pp], dtype=float).reshape(-1, dim),
        "pressure_radii": np.array([p.radius for p in pp], dtype=float),
        "pressure_groups": np.array([group(p.group) for p in pp], dtype=np.int64),
        "pressure_faces": np.concatenate([np.asarray(f, dtype=float) for f in faces]).reshape(-1, dim)
        if faces else np.zeros((0, dim)),
        "pressure_face_counts": np.array([len(f) for f in faces], dtype=np.int64),
        "level_lines": np.array([p.horizontal for p in wl], dtype=float).reshape(-1, dim - 1),
        "level_radii": np.array([p.radius for p in wl], dtype=float),
        "level_groups": np.array([group(p.group) for p in wl], dtype=np.int64),
        "floor": float(case.tank_min[-1]),
        "force_groups": np.array([group(p.group) for p in fp], dtype=np.int64),
        "force_moment_about": np.array([p.moment_about for p in fp], dtype=float).reshape(-1, dim),
        "area": np.ascontiguousarray(particles.area, dtype=float).reshape(n, dim),
        "area_moment": np.ascontiguousarray(particles.area_moment, dtype=float).reshape(n, -1),
        "face_depth": 0.5 * case.l0,
    }


class ProbeSampler:
    """Every probe of a case, read after every step and written as a sensor's data logger
    samples it: at every step (``rate`` 0) or at t = k / ``rate``, each sample interpolated
    linearly in time between the step before and the step after it. The values are raw:
    nothing is filtered (a filter is an option of the analysis, never of the run).

    :meth:`attach` has the engine read the probes at the end of every step (its rows come
    back with ``Engine.probe_rows``, the values now with ``Engine.read_probes``); :meth:`read`
    gives the same values from the particle arrays here (one flat vector: pressures, levels,
    forces); :meth:`after_step` takes that vector at a step's end and returns the rows due,
    [(time, vector)].
    """

    def __init__(self, case, rate: float) -> None:
        self.case = case
        self.rate = float(rate)
        self.sizes = (len(case.pressure_probes), len(case.water_level_probes), len(force_columns(case)))
        self.last: Optional[Tuple[float, np.ndarray]] = None  # the last step's (time, values)
        self.next_k = 0  # index of the next sample time k / rate

    @property
    def empty(self) -> bool:
        return sum(self.sizes) == 0

    def attach(self, sim) -> None:
        """Has the engine of ``sim`` read these probes at the end of every step."""
        sim.engine.set_probes(engine_probe_spec(self.case, sim.particles))

    def read(self, sim) -> np.ndarray:
        """The probes of ``sim`` now, flat (pressures, then levels, then forces), evaluated here
        on its particle arrays by the functions of this module: the reference the engine's own
        readings (``engine.read_probes``, ``engine.probe_rows``) are checked against."""
        case, parts = self.case, []
        pos, kinds, pressure = sim.positions, sim.kinds, sim.pressure
        if self.sizes[0]:
            parts.append(sample_pressure(case, pos, pressure, kinds, sim.particles))
        if self.sizes[1]:
            parts.append(sample_water_level(case, pos, kinds, sim.particles))
        if self.sizes[2]:
            parts.append(sample_forces(case, sim.particles, pressure, pos))
        return np.concatenate([np.asarray(p, dtype=float) for p in parts]) if parts else np.zeros(0)

    def split(self, values: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(pressures, levels, forces) of a flat vector."""
        a, b, _ = self.sizes
        return values[:a], values[a:a + b], values[a + b:]

    def start(self, time: float, values: np.ndarray, written_until: Optional[float] = None) -> list:
        """Begin at ``time`` with ``values``; returns the first row unless the rows up to
        ``written_until`` were written already (a resumed run)."""
        self.last = (float(time), np.asarray(values, dtype=float))
        if self.rate <= 0.0:
            return [] if written_until is not None and written_until >= time else [(float(time), self.last[1])]
        # the first sample time k / rate at or after `time` (after `written_until` if given)
        after = time if written_until is None else max(time, np.nextafter(written_until, math.inf))
        self.next_k = int(math.ceil(after * self.rate - 1e-9))
        return self.after_step(time, values, first=True)

    def after_step(self, time: float, values: np.ndarray, first: bool = False) -> list:
        """The rows due once a step has ended at ``time`` with ``values``."""
        values = np.asarray(values, dtype=float)
        if self.rate <= 0.0:
            self.last = (float(time), values)
            return [(float(time), values)]
        t0, v0 = self.last
        rows = []
        while True:
            ts = self.next_k / self.rate
            if ts > time * (1.0 + 1e-15) + 1e-300:
                break
            if first or time <= t0:
                v = values
            else:
                v = v0 + (values - v0) * ((ts - t0) / (time - t0))
            rows.append((ts, v))
            self.next_k += 1
        self.last = (float(time), values)
        return rows
