"""Closed boundaries on the particle lattice: triangle meshes (3D), polygons (2D), boxes.

A :class:`Boundary` is a closed, consistently oriented surface — triangles in 3D, segments in
2D — whose normals point **out of** the region it encloses (positive enclosed volume, the STL
convention). Three operations place it on the l0 lattice of a case (cell centres at
``origin + (i + 0.5) l0``, see :mod:`mpsflow.geometry`):

* :func:`inside_cells` — which cell centres lie inside (fluid fill, solid side of a wall);
* :func:`surface_distance` — distance from cell centres to the surface and the direction to
  the nearest surface point (wall and dummy layers, wall normals);
* :func:`surface_samples` — the surface cut into small pieces with their area vectors (the
  area each wall particle stands for, for forces and moments).

In 2D a boundary comes from a polygon file (``.csv``/``.txt``/``.xy``: one ``x, y`` vertex
per line, the polygon closed from the last vertex back to the first) or from a closed
triangle mesh cut by the plane z = const halfway up its z-range (:func:`section_at_z`): a
3D CAD part extruded along z gives its outline, so one mesh file serves 2D and 3D cases.

Everything is vectorised numpy; no spatial index library is needed, so the cost grows with
the surface area over l0^(d-1) and the band width, not with faces × cells.
"""

from __future__ import annotations

import functools
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence, Tuple

import numpy as np

__all__ = [
    "MeshError",
    "Boundary",
    "box_boundary",
    "load_mesh",
    "check_closed",
    "inside_cells",
    "surface_distance",
    "surface_samples",
]

#: Pairs (simplex, cell) evaluated at once; bounds the temporary memory (~100 B per pair).
_CHUNK_PAIRS = 500_000


class MeshError(ValueError):
    """A mesh that cannot bound a region: unreadable, open, non-manifold or inverted."""


@dataclass(frozen=True)
class Boundary:
    """A closed, outward-oriented boundary: ``simplices`` index ``vertices``.

    3D: triangles (F, 3), normal (v1 − v0) × (v2 − v0) points out of the enclosed region.
    2D: segments (F, 2) traversed counter-clockwise, the enclosed region on their left, so the
    outward normal of v0 → v1 is (dy, −dx).
    """

    vertices: np.ndarray  # (V, dim) float64, metres
    simplices: np.ndarray  # (F, dim) int64
    label: str = "boundary"  # for messages: the file name, or "box"
    #: (lo, hi, open_top) when this is an axis-aligned box (:func:`box_boundary`)
    box: Optional[Tuple[np.ndarray, np.ndarray, bool]] = None

    @property
    def dim(self) -> int:
        return int(self.vertices.shape[1])

    @property
    def bounds(self) -> Tuple[np.ndarray, np.ndarray]:
        used = self.vertices[np.unique(self.simplices)]
        return used.min(axis=0), used.max(axis=0)

    def area_vectors(self) -> np.ndarray:
        """Outward normal × area (3D) or × length (2D) of every simplex, (F, dim)."""
        v = self.vertices[self.simplices]
        if self.dim == 3:
            return 0.5 * np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
        d = v[:, 1] - v[:, 0]
        return np.stack([d[:, 1], -d[:, 0]], axis=1)

    @property
    def area(self) -> float:
        """Surface area (3D) or perimeter (2D)."""
        return float(np.linalg.norm(self.area_vectors(), axis=1).sum())

    @property
    def volume(self) -> float:
        """Signed enclosed volume (3D) or area (2D), by the divergence theorem: positive when
        the normals point outwards."""
        v = self.vertices[self.simplices]
        if self.dim == 3:
            return float(np.einsum("ij,ij->i", v[:, 0], np.cross(v[:, 1], v[:, 2])).sum() / 6.0)
        return float(0.5 * (v[:, 0, 0] * v[:, 1, 1] - v[:, 1, 0] * v[:, 0, 1]).sum())


def box_boundary(lo: Sequence[float], hi: Sequence[float], open_top: bool = False) -> Boundary:
    """The surface of the axis-aligned box [lo, hi], outward oriented. ``open_top`` leaves out
    the face at the top of the last axis (the surface is then not closed: for samples only)."""
    lo = np.asarray(lo, dtype=float)
    hi = np.asarray(hi, dtype=float)
    dim = lo.shape[0]
    if dim == 2:
        v = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])
        s = np.array([[0, 1], [1, 2], [2, 3], [3, 0]])
        if open_top:
            s = s[[0, 1, 3]]
        return Boundary(v, s, "box", (lo, hi, open_top))
    # corners: bit a of the index selects hi on axis a
    v = np.array([[hi[a] if (k >> a) & 1 else lo[a] for a in range(3)] for k in range(8)])
    quads = [  # each face counter-clockwise seen from outside
        ([0, 2, 3, 1], "z-"),
        ([4, 5, 7, 6], "z+"),
        ([0, 1, 5, 4], "y-"),
        ([2, 6, 7, 3], "y+"),
        ([0, 4, 6, 2], "x-"),
        ([1, 3, 7, 5], "x+"),
    ]
    tris = []
    for q, name in quads:
        if open_top and name == "z+":
            continue
        tris += [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]
    return Boundary(v, np.array(tris, dtype=np.int64), "box", (lo, hi, open_top))


# --------------------------------------------------------------------------- loading, checks
def check_closed(b: Boundary) -> None:
    """Raise :class:`MeshError` unless ``b`` is closed (every edge shared by exactly two
    faces), consistently oriented and encloses a positive volume (outward normals).

    The messages name what is wrong and where: the number of open edges and the box they lie
    in, or the signed volume."""
    if b.simplices.shape[0] == 0:
        raise MeshError(f"{b.label}: has no faces")
    if b.dim == 3:
        f = b.simplices
        directed = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]], axis=0)
        undirected = np.sort(directed, axis=1)
        edges, counts = np.unique(undirected, axis=0, return_counts=True)
        open_edges = edges[counts == 1]
        if open_edges.shape[0]:
            mid = 0.5 * (b.vertices[open_edges[:, 0]] + b.vertices[open_edges[:, 1]])
            raise MeshError(
                f"{b.label}: not closed (not watertight): {open_edges.shape[0]} open edge(s), "
                f"each used by one face only, between {_fmt(mid.min(axis=0))} and "
                f"{_fmt(mid.max(axis=0))} m (first at {_fmt(mid[0])} m); close the holes"
            )
        many = edges[counts > 2]
        if many.shape[0]:
            mid = 0.5 * (b.vertices[many[:, 0]] + b.vertices[many[:, 1]])
            raise MeshError(
                f"{b.label}: not a closed surface: {many.shape[0]} edge(s) shared by more than "
                f"two faces (non-manifold), the first at {_fmt(mid[0])} m"
            )
        _, dcounts = np.unique(directed, axis=0, return_counts=True)
        if np.any(dcounts > 1):
            raise MeshError(
                f"{b.label}: faces are not consistently oriented: {int((dcounts > 1).sum())} "
                f"edge(s) traversed twice in the same direction; fix the face winding"
            )
    else:
        s = b.simplices
        out_count = np.bincount(s[:, 0], minlength=b.vertices.shape[0])
        in_count = np.bincount(s[:, 1], minlength=b.vertices.shape[0])
        bad = np.flatnonzero(out_count != in_count)
        if bad.shape[0]:
            where = b.vertices[bad]
            raise MeshError(
                f"{b.label}: the polygon is not closed: {bad.shape[0]} segment end(s) meet no "
                f"other segment, between {_fmt(where.min(axis=0))} and {_fmt(where.max(axis=0))} m "
                f"(first at {_fmt(where[0])} m)"
            )
    vol = b.volume
    what = "volume" if b.dim == 3 else "area"
    unit = "m³" if b.dim == 3 else "m²"
    if vol < 0.0:
        raise MeshError(
            f"{b.label}: inverted normals: the enclosed {what} is {vol:.6g} {unit} (negative), "
            f"so the faces' normals point inwards; flip the faces (e.g. trimesh mesh.invert())"
        )
    if vol == 0.0:
        raise MeshError(f"{b.label}: encloses no {what}")


def _fmt(x: np.ndarray) -> str:
    return "(" + ", ".join(f"{float(v):.6g}" for v in x) + ")"


#: Suffixes read as 2D polygon files (one "x, y" vertex per line).
POLYGON_SUFFIXES = (".csv", ".txt", ".xy")


def load_mesh(
    path: os.PathLike,
    scale: float = 1.0,
    translate: Optional[Sequence[float]] = None,
    dim: int = 3,
    section_z: Optional[float] = None,
) -> Boundary:
    """Read a closed boundary, scale it by ``scale`` then shift it by ``translate`` (metres),
    and check it with :func:`check_closed`. ``dim = 3``: a triangle mesh (any format trimesh
    reads: STL, OBJ, PLY, OFF, GLB ...). ``dim = 2``: a polygon file (:data:`POLYGON_SUFFIXES`)
    or a triangle mesh's section by the plane z = ``section_z`` in the file's coordinates
    (before ``scale``; default halfway up its z-range; :func:`section_at_z`). Results are
    cached per file (path, size, modification time)."""
    p = Path(path)
    try:
        st = p.stat()
    except FileNotFoundError:
        raise MeshError(f"{p}: no such mesh file") from None
    except OSError as e:
        raise MeshError(f"{p}: cannot be read: {e.strerror}") from None
    if not p.is_file():
        raise MeshError(f"{p}: is not a file")
    tr = tuple(float(t) for t in translate) if translate is not None else (0.0,) * dim
    if len(tr) != dim:
        raise MeshError(f"{p.name}: translate has {len(tr)} components for a {dim}D case")
    if section_z is not None:
        if dim != 2:
            raise MeshError(f"{p.name}: section_z applies to a 2D case (this one is {dim}D)")
        if p.suffix.lower() in POLYGON_SUFFIXES:
            raise MeshError(f"{p.name}: section_z applies to a triangle mesh, not to a polygon file")
        section_z = float(section_z)
    return _load_cached(str(p.resolve()), st.st_size, st.st_mtime_ns, float(scale), tr, int(dim), section_z)


@functools.lru_cache(maxsize=32)
def _load_cached(
    path: str, size: int, mtime: int, scale: float, translate: Tuple[float, ...], dim: int, section_z: Optional[float]
) -> Boundary:
    label = Path(path).name
    if dim == 2:
        if Path(path).suffix.lower() in POLYGON_SUFFIXES:
            b = _read_polygon(path, label)
        else:
            b = section_at_z(_read_triangles(path, label, 1.0, (0.0, 0.0, 0.0)), section_z)
        b = Boundary(b.vertices * scale + np.asarray(translate, dtype=np.float64), b.simplices, label)
        check_closed(b)
        return b
    return _read_triangles(path, label, scale, translate)


def _read_triangles(path: str, label: str, scale: float, translate) -> Boundary:
    import trimesh

    try:
        mesh = trimesh.load(path, force="mesh", process=True)
    except Exception as e:  # trimesh raises many kinds for unreadable files
        raise MeshError(f"{label}: cannot be read as a triangle mesh: {e}") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise MeshError(f"{label}: holds no triangles")
    v = np.asarray(mesh.vertices, dtype=np.float64) * scale + np.asarray(translate, dtype=np.float64)
    f = np.asarray(mesh.faces, dtype=np.int64)
    # drop faces of zero area: they bound nothing and have no normal
    b = Boundary(v, f, label)
    keep = np.linalg.norm(b.area_vectors(), axis=1) > 0.0
    b = Boundary(v, f[keep], label)
    check_closed(b)
    return b


def _read_polygon(path: str, label: str) -> Boundary:
    """A polygon file: one vertex "x, y" (comma or blank separated) per line, ``#`` comments;
    closed from the last vertex to the first (a repeated first vertex at the end is dropped).
    Oriented counter-clockwise (a list of points has no inside or outside of its own)."""
    rows = []
    with open(path, encoding="utf-8") as fh:
        for k, line in enumerate(fh, 1):
            text = line.split("#", 1)[0].replace(",", " ").split()
            if not text:
                continue
            try:
                xy = [float(t) for t in text]
            except ValueError:
                raise MeshError(f"{label}: line {k}: expected two numbers x, y, got {line.strip()!r}") from None
            if len(xy) != 2:
                raise MeshError(f"{label}: line {k}: expected two numbers x, y, got {len(xy)}")
            rows.append(xy)
    v = np.asarray(rows, dtype=np.float64).reshape(-1, 2)
    if v.shape[0] >= 2 and np.array_equal(v[0], v[-1]):
        v = v[:-1]
    if v.shape[0] < 3:
        raise MeshError(f"{label}: a polygon needs at least 3 vertices, the file has {v.shape[0]}")
    n = v.shape[0]
    seg = np.stack([np.arange(n), (np.arange(n) + 1) % n], axis=1)
    b = Boundary(v, seg, label)
    if b.volume < 0.0:
        b = Boundary(v, seg[:, ::-1].copy(), label)
    return b


def section_at_z(mesh: Boundary, z: Optional[float] = None) -> Boundary:
    """The 2D boundary cut from a closed 3D mesh by the plane z = ``z`` (default: halfway up
    the mesh's z-range; either way moved off any vertex by 7.3e-7 of the range at a time),
    outward oriented: each crossing triangle gives
    one segment, directed so that its 2D outward normal (dy, −dx) agrees with the projection
    of the triangle's outward normal. Crossing points are shared through the edge they lie on,
    so the segments of a closed mesh join into closed polygons."""
    v, f = mesh.vertices, mesh.simplices
    zs = v[:, 2]
    lo, hi = float(zs.min()), float(zs.max())
    if not hi > lo:
        raise MeshError(f"{mesh.label}: flat in z, no section to take for a 2D case")
    if z is None:
        z = 0.5 * (lo + hi)
    elif not lo < z < hi:
        raise MeshError(
            f"{mesh.label}: section_z = {z:.6g} m is outside the mesh's z-range "
            f"[{lo:.6g}, {hi:.6g}] m: the plane does not cut it"
        )
    eps = 1e-9 * (hi - lo)
    while np.any(np.abs(zs - z) <= eps):  # a vertex on the plane: move off it
        z += 7.3e-7 * (hi - lo)
    above = zs[f] > z  # (F, 3)
    n_above = above.sum(axis=1)
    cross = (n_above == 1) | (n_above == 2)
    fc, ac = f[cross], above[cross]
    if fc.shape[0] == 0:
        raise MeshError(f"{mesh.label}: the plane z = {z:.6g} m does not cut the mesh")
    # the two edges of each crossing triangle whose ends lie on different sides
    edges = np.stack([fc[:, [0, 1]], fc[:, [1, 2]], fc[:, [2, 0]]], axis=1)  # (C, 3, 2)
    side = np.stack([ac[:, 0] != ac[:, 1], ac[:, 1] != ac[:, 2], ac[:, 2] != ac[:, 0]], axis=1)
    e = edges[side].reshape(-1, 2, 2)  # (C, 2 edges, 2 ends), in the triangle's order
    key = np.sort(e.reshape(-1, 2), axis=1)
    uniq, idx = np.unique(key, axis=0, return_inverse=True)
    a, b = v[uniq[:, 0]], v[uniq[:, 1]]
    t = (z - a[:, 2]) / (b[:, 2] - a[:, 2])
    pts = a[:, :2] + t[:, None] * (b[:, :2] - a[:, :2])
    seg = idx.reshape(-1, 2)
    normal = np.cross(v[fc[:, 1]] - v[fc[:, 0]], v[fc[:, 2]] - v[fc[:, 0]])[:, :2]
    d = pts[seg[:, 1]] - pts[seg[:, 0]]
    flip = d[:, 1] * normal[:, 0] - d[:, 0] * normal[:, 1] < 0.0
    seg[flip] = seg[flip][:, ::-1]
    keep = np.linalg.norm(d, axis=1) > 0.0
    return Boundary(pts, seg[keep], f"{mesh.label} (section at z = {z:.6g} m)")


# --------------------------------------------------------------------------- lattice helpers
def _to_lattice(b: Boundary, origin: np.ndarray, l0: float) -> np.ndarray:
    """Vertices in lattice units: the centre of cell i sits at the integer i."""
    return (b.vertices - origin) / l0 - 0.5


def _enumerate_boxes(lo: np.ndarray, hi: np.ndarray):
    """For integer boxes [lo_k, hi_k] (inclusive, (K, n)), yield chunks of (box index, cell
    index (M, n)) listing every integer point of every box."""
    size = np.maximum(hi - lo + 1, 0)
    count = np.prod(size, axis=1)
    order = np.arange(lo.shape[0])
    start = 0
    while start < order.shape[0]:
        # take boxes until the chunk holds about _CHUNK_PAIRS points (at least one box)
        csum = np.cumsum(count[start:])
        stop = start + max(1, int(np.searchsorted(csum, _CHUNK_PAIRS, side="right")))
        sel = order[start:stop]
        start = stop
        n = count[sel]
        total = int(n.sum())
        if total == 0:
            continue
        box = np.repeat(sel, n)
        local = np.arange(total) - np.repeat(np.cumsum(n) - n, n)  # rank within its box
        cells = np.empty((total, lo.shape[1]), dtype=np.int64)
        s = size[box]
        for a in range(lo.shape[1] - 1, -1, -1):  # last axis fastest
            cells[:, a] = lo[box, a] + local % s[:, a]
            local = local // s[:, a]
        yield box, cells


# --------------------------------------------------------------------------- inside test
def inside_cells(
    b: Boundary, origin: Sequence[float], l0: float, lo: Sequence[int], hi: Sequence[int]
) -> np.ndarray:
    """Boolean array of shape ``hi - lo``: is the centre of lattice cell ``lo + k`` inside ``b``?

    Each lattice column along the last axis is a ray. Where it crosses a simplex, the
    crossing's sign is +1 if the outward normal points up the column and −1 if down; the
    winding number of a cell centre is the sum of the signs of the crossings above it, and the
    centre is inside when that is positive (the ray-crossing form of the winding number).
    Crossings are found by rasterising every simplex onto the columns with exact tie rules —
    the half-open interval in 2D, the top-left rule of triangle rasterisation in 3D, evaluated
    on each shared edge in one canonical order so that both faces of an edge see bit-for-bit
    opposite edge functions — so a column through an edge or a vertex is counted once, and
    a closed surface gives a consistent answer for every column. A centre exactly on an upward
    face counts as outside, on a downward face as inside (half-open in height too).
    """
    origin = np.asarray(origin, dtype=float)
    lo = np.asarray(lo, dtype=np.int64)
    hi = np.asarray(hi, dtype=np.int64)
    shape = tuple(int(x) for x in np.maximum(hi - lo, 0))
    if min(shape, default=0) == 0:
        return np.zeros(shape, dtype=bool)
    q = _to_lattice(b, origin, l0)
    if b.dim == 2:
        col, height, sign = _crossings_2d(q, b.simplices, lo, hi)
    else:
        col, height, sign = _crossings_3d(q, b.simplices, lo, hi)
    ncol = int(np.prod(shape[:-1]))
    nz = shape[-1]
    # sign s at every cell k with k < height: a difference array along the column
    diff = np.zeros((ncol, nz + 1), dtype=np.int64)
    top = np.clip(np.ceil(height).astype(np.int64) - lo[-1], 0, nz)
    np.add.at(diff, (col, np.zeros_like(col)), sign)
    np.add.at(diff, (col, top), -sign)
    winding = np.cumsum(diff[:, :nz], axis=1)
    return (winding > 0).reshape(shape)


def _crossings_2d(q, seg, lo, hi):
    a, c = q[seg[:, 0]], q[seg[:, 1]]
    dx = c[:, 0] - a[:, 0]
    keep = dx != 0.0  # vertical segments are never crossed by a vertical ray
    a, c, dx = a[keep], c[keep], dx[keep]
    xmin = np.minimum(a[:, 0], c[:, 0])
    xmax = np.maximum(a[:, 0], c[:, 0])
    i0 = np.maximum(np.ceil(xmin).astype(np.int64), lo[0])  # half-open [xmin, xmax)
    i1 = np.minimum(np.ceil(xmax).astype(np.int64) - 1, hi[0] - 1)
    cols, heights, signs = [], [], []
    for k, x in _enumerate_boxes(i0[:, None], i1[:, None]):
        x = x[:, 0]
        t = (x - a[k, 0]) / dx[k]
        y = a[k, 1] + t * (c[k, 1] - a[k, 1])
        cols.append(x - lo[0])
        heights.append(y)
        signs.append(np.where(dx[k] < 0.0, 1, -1))  # outward normal (dy, -dx) up iff dx < 0
    return _cat(cols, heights, signs)


def _edge_function(p0, p1, x, y):
    """Edge function cross(p1 − p0, p − p0) of the directed edge tri_from → tri_to, evaluated
    from the lexicographically smaller endpoint so that the two faces sharing an edge get
    exactly opposite values (not merely opposite up to rounding)."""
    swap = (p0[:, 0] > p1[:, 0]) | ((p0[:, 0] == p1[:, 0]) & (p0[:, 1] > p1[:, 1]))
    a = np.where(swap[:, None], p1, p0)
    c = np.where(swap[:, None], p0, p1)
    e = (c[:, 0] - a[:, 0]) * (y - a[:, 1]) - (c[:, 1] - a[:, 1]) * (x - a[:, 0])
    return np.where(swap, -e, e)


def _covers(e, d):
    """Top-left rule for a counter-clockwise triangle (y up): a point on an edge belongs to the
    triangle when the edge goes down (left edge) or, horizontal, goes left (top edge)."""
    tie = (d[:, 1] < 0.0) | ((d[:, 1] == 0.0) & (d[:, 0] < 0.0))
    return (e > 0.0) | ((e == 0.0) & tie)


def _crossings_3d(q, tri, lo, hi):
    p = q[tri]  # (F, 3, 3)
    xy = p[:, :, :2]
    area2 = (xy[:, 1, 0] - xy[:, 0, 0]) * (xy[:, 2, 1] - xy[:, 0, 1]) - (xy[:, 1, 1] - xy[:, 0, 1]) * (
        xy[:, 2, 0] - xy[:, 0, 0]
    )
    keep = area2 != 0.0  # faces seen edge-on are never crossed by a vertical ray
    p, area2 = p[keep], area2[keep]
    sign = np.where(area2 > 0.0, 1, -1)  # counter-clockwise from above: outward normal up
    # make every triangle counter-clockwise in projection (swap vertices 1 and 2 if not)
    flip = area2 < 0.0
    p[flip, 1], p[flip, 2] = p[flip, 2].copy(), p[flip, 1].copy()
    area2 = np.abs(area2)
    lo_b = np.maximum(np.ceil(p[:, :, :2].min(axis=1)).astype(np.int64), lo[:2])
    hi_b = np.minimum(np.floor(p[:, :, :2].max(axis=1)).astype(np.int64), hi[:2] - 1)
    cols, heights, signs = [], [], []
    ny = int(hi[1] - lo[1])
    for k, ij in _enumerate_boxes(lo_b, hi_b):
        x = ij[:, 0].astype(np.float64)
        y = ij[:, 1].astype(np.float64)
        v0, v1, v2 = p[k, 0], p[k, 1], p[k, 2]
        e0 = _edge_function(v1[:, :2], v2[:, :2], x, y)  # opposite vertex 0
        e1 = _edge_function(v2[:, :2], v0[:, :2], x, y)
        e2 = _edge_function(v0[:, :2], v1[:, :2], x, y)
        hit = (
            _covers(e0, v2[:, :2] - v1[:, :2])
            & _covers(e1, v0[:, :2] - v2[:, :2])
            & _covers(e2, v1[:, :2] - v0[:, :2])
        )
        if not np.any(hit):
            continue
        k, ij = k[hit], ij[hit]
        e0, e1, e2 = e0[hit], e1[hit], e2[hit]
        # z0 + λ1 (z1 − z0) + λ2 (z2 − z0): exactly z0 on a level face
        z0 = p[k, 0, 2]
        z = z0 + (e1 * (p[k, 1, 2] - z0) + e2 * (p[k, 2, 2] - z0)) / area2[k]
        cols.append((ij[:, 0] - lo[0]) * ny + (ij[:, 1] - lo[1]))
        heights.append(z)
        signs.append(sign[k])
    return _cat(cols, heights, signs)


def _cat(cols, heights, signs):
    if not cols:
        return np.empty(0, np.int64), np.empty(0), np.empty(0, np.int64)
    return np.concatenate(cols), np.concatenate(heights), np.concatenate(signs).astype(np.int64)


# --------------------------------------------------------------------------- distance
def _closest_on_segments(p, a, c):
    """Closest points to p on the segments a–c (row-wise)."""
    d = c - a
    dd = np.einsum("ij,ij->i", d, d)
    t = np.einsum("ij,ij->i", p - a, d) / np.where(dd > 0.0, dd, 1.0)
    t = np.clip(t, 0.0, 1.0)
    return a + t[:, None] * d


def _closest_on_triangles(p, a, b, c):
    """Closest points to p on the triangles abc (row-wise): the projection onto the plane if
    it falls inside the triangle (all barycentric coordinates >= 0), else the nearest of the
    closest points on the three edges."""
    ab, ac = b - a, c - a
    n = np.cross(ab, ac)
    nn = np.einsum("ij,ij->i", n, n)
    ok = nn > 0.0
    ap = p - a
    dist = np.einsum("ij,ij->i", ap, n) / np.where(ok, nn, 1.0)
    proj = p - dist[:, None] * n
    # barycentric coordinates: proj − a = w_b ab + w_c ac; crossing with ac and with ab
    # isolates each: (proj − a) × ac = w_b n, ab × (proj − a) = w_c n
    rel = proj - a
    w_b = np.einsum("ij,ij->i", np.cross(rel, ac), n) / np.where(ok, nn, 1.0)
    w_c = np.einsum("ij,ij->i", np.cross(ab, rel), n) / np.where(ok, nn, 1.0)
    inside = ok & (w_b >= 0.0) & (w_c >= 0.0) & (w_b + w_c <= 1.0)
    best = proj.copy()
    out = ~inside
    if np.any(out):
        po = p[out]
        cands = [
            _closest_on_segments(po, a[out], b[out]),
            _closest_on_segments(po, b[out], c[out]),
            _closest_on_segments(po, c[out], a[out]),
        ]
        d2 = np.stack([np.einsum("ij,ij->i", po - x, po - x) for x in cands], axis=1)
        pick = np.argmin(d2, axis=1)
        best[out] = np.choose(pick[:, None], cands)
    return best


def surface_distance(
    b: Boundary,
    origin: Sequence[float],
    l0: float,
    lo: Sequence[int],
    hi: Sequence[int],
    max_distance: float,
    on_surface_sign: float = 1.0,
):
    """Distance from each cell centre of the box [lo, hi) to the surface of ``b``, for the
    cells within ``max_distance`` of it (others get +inf), and the unit direction from the
    centre to the nearest surface point.

    Where several surface points are nearest (a cell on the bisector of an edge), the
    direction is the mean of the directions to the distinct nearest points: the diagonal at
    a box's edge, as for the box tank. A centre on the surface takes the outward face normal
    times ``on_surface_sign`` (−1 when the caller's cells lie outside the surface).

    Returns ``(distance, direction)`` with shapes ``hi - lo`` and ``hi - lo + (dim,)``.
    """
    origin = np.asarray(origin, dtype=float)
    lo = np.asarray(lo, dtype=np.int64)
    hi = np.asarray(hi, dtype=np.int64)
    dim = b.dim
    shape = tuple(int(x) for x in np.maximum(hi - lo, 0))
    ncell = int(np.prod(shape))
    dist = np.full(ncell, np.inf)
    if ncell == 0:
        return dist.reshape(shape), np.zeros(shape + (dim,))
    v = b.vertices[b.simplices]  # (F, dim, dim)
    reach = max_distance / l0
    vmin = (v.min(axis=1) - origin) / l0 - 0.5
    vmax = (v.max(axis=1) - origin) / l0 - 0.5
    box_lo = np.maximum(np.ceil(vmin - reach).astype(np.int64), lo)
    box_hi = np.minimum(np.floor(vmax + reach).astype(np.int64), hi - 1)
    normals = b.area_vectors()
    normals = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    strides = np.array([int(np.prod(shape[a + 1 :])) for a in range(dim)], dtype=np.int64)
    keep_cell, keep_d, keep_pt, keep_face = [], [], [], []
    for k, cells in _enumerate_boxes(box_lo, box_hi):
        x = origin + (cells + 0.5) * l0
        if dim == 2:
            cp = _closest_on_segments(x, v[k, 0], v[k, 1])
        else:
            cp = _closest_on_triangles(x, v[k, 0], v[k, 1], v[k, 2])
        d = np.sqrt(np.einsum("ij,ij->i", x - cp, x - cp))
        near = d <= max_distance
        flat = ((cells[near] - lo) * strides).sum(axis=1)
        keep_cell.append(flat)
        keep_d.append(d[near])
        keep_pt.append(cp[near])
        keep_face.append(k[near])
        np.minimum.at(dist, flat, d[near])
    direction = np.zeros((ncell, dim))
    if keep_cell:
        cell = np.concatenate(keep_cell)
        d = np.concatenate(keep_d)
        pt = np.concatenate(keep_pt)
        face = np.concatenate(keep_face)
        tol = 1e-6 * l0
        nearest = d <= dist[cell] + tol
        cell, d, pt, face = cell[nearest], d[nearest], pt[nearest], face[nearest]
        # distinct nearest points per cell (a point shared by several faces counts once)
        key = np.concatenate([cell[:, None].astype(np.float64), np.rint(pt / tol)], axis=1)
        _, first = np.unique(key, axis=0, return_index=True)
        cell, d, pt, face = cell[first], d[first], pt[first], face[first]
        centre = origin + (_unravel(cell, shape) + lo + 0.5) * l0
        on_surface = d < tol
        u = np.where(on_surface[:, None], 0.0, (pt - centre) / np.where(on_surface, 1.0, d)[:, None])
        np.add.at(direction, cell, u)
        surf_cells = cell[on_surface]
        if surf_cells.size:
            np.add.at(direction, surf_cells, on_surface_sign * normals[face[on_surface]])
        norm = np.linalg.norm(direction, axis=1)
        ok = norm > 0.0
        direction[ok] /= norm[ok, None]
    return dist.reshape(shape), direction.reshape(shape + (dim,))


def _unravel(flat: np.ndarray, shape: Tuple[int, ...]) -> np.ndarray:
    return np.stack(np.unravel_index(flat, shape), axis=1).astype(np.int64)


# --------------------------------------------------------------------------- surface samples
def surface_samples(b: Boundary, spacing: float, origin: Optional[Sequence[float]] = None, l0: Optional[float] = None):
    """The surface cut into pieces no longer than ``spacing``: every segment into equal
    parts, every triangle into n² congruent triangles (n equal steps along two edges). A box
    with a lattice given (``origin``, ``l0``) is cut into rectangles along the lattice's cell
    boundaries first, so that no piece straddles two lattice columns.

    Returns ``(points, area_vectors, moment_vectors)``: each piece's centroid, its outward
    normal × area (× length in 2D), and centroid × area vector (3D: a vector; 2D: the z
    component, shape (M,)). On a flat piece these are exact integrals: ∫ n dA and ∫ r × n dA.
    """
    if b.box is not None and origin is not None and l0 is not None:
        return _box_samples(b, spacing, np.asarray(origin, dtype=float), float(l0))
    v = b.vertices[b.simplices]
    av = b.area_vectors()
    if b.dim == 2:
        length = np.linalg.norm(v[:, 1] - v[:, 0], axis=1)
        n = _pieces(length, spacing)
        seg = np.repeat(np.arange(v.shape[0]), n)
        local = np.arange(seg.shape[0]) - np.repeat(np.cumsum(n) - n, n)
        t = (local + 0.5) / n[seg]
        pts = v[seg, 0] + t[:, None] * (v[seg, 1] - v[seg, 0])
        a = av[seg] / n[seg, None]
        mom = pts[:, 0] * a[:, 1] - pts[:, 1] * a[:, 0]
        return pts, a, mom
    edges = np.stack(
        [
            np.linalg.norm(v[:, 1] - v[:, 0], axis=1),
            np.linalg.norm(v[:, 2] - v[:, 1], axis=1),
            np.linalg.norm(v[:, 0] - v[:, 2], axis=1),
        ],
        axis=1,
    )
    n = _pieces(edges.max(axis=1), spacing)
    pts_all, a_all = [], []
    for m in np.unique(n):
        faces = np.nonzero(n == m)[0]
        uv = _subdivision_centroids(int(m))  # (m², 2) barycentric (along ab, along ac)
        base = v[faces, 0]
        ab = v[faces, 1] - base
        ac = v[faces, 2] - base
        pts = base[:, None, :] + uv[None, :, 0:1] * ab[:, None, :] + uv[None, :, 1:2] * ac[:, None, :]
        a = np.repeat((av[faces] / (m * m))[:, None, :], uv.shape[0], axis=1)
        pts_all.append(pts.reshape(-1, 3))
        a_all.append(a.reshape(-1, 3))
    pts = np.concatenate(pts_all)
    a = np.concatenate(a_all)
    return pts, a, np.cross(pts, a)


def _pieces(length: np.ndarray, spacing: float) -> np.ndarray:
    """Number of equal pieces no longer than ``spacing`` (a length that is a whole multiple
    of the spacing up to rounding is not given an extra sliver)."""
    return np.maximum(np.ceil(np.asarray(length) / spacing - 1e-9).astype(np.int64), 1)


def _cuts(lo: float, hi: float, origin: float, l0: float, spacing: float) -> Tuple[np.ndarray, np.ndarray]:
    """Midpoints and lengths of the pieces of [lo, hi] cut at the lattice's cell boundaries
    origin + i l0 and then into equal pieces no longer than ``spacing``."""
    i0 = math.floor((lo - origin) / l0) + 1
    i1 = math.ceil((hi - origin) / l0) - 1
    inner = origin + np.arange(i0, i1 + 1) * l0
    edges = np.unique(np.concatenate([[lo], inner[(inner > lo) & (inner < hi)], [hi]]))
    length = np.diff(edges)
    n = _pieces(length, spacing)
    which = np.repeat(np.arange(length.shape[0]), n)
    rank = np.arange(which.shape[0]) - np.repeat(np.cumsum(n) - n, n)
    piece = length[which] / n[which]
    return edges[which] + (rank + 0.5) * piece, piece


def _box_samples(b: Boundary, spacing: float, origin: np.ndarray, l0: float):
    lo, hi, open_top = b.box
    dim = lo.shape[0]
    pts_all, a_all = [], []
    for axis in range(dim):
        others = [a for a in range(dim) if a != axis]
        cuts = [_cuts(lo[a], hi[a], origin[a], l0, spacing) for a in others]
        mids = np.meshgrid(*[c[0] for c in cuts], indexing="ij")
        sizes = np.meshgrid(*[c[1] for c in cuts], indexing="ij")
        piece_area = np.prod(np.stack([s.ravel() for s in sizes], axis=1), axis=1)
        for side, value in ((-1.0, lo[axis]), (1.0, hi[axis])):
            if open_top and axis == dim - 1 and side > 0:
                continue
            pts = np.empty((piece_area.shape[0], dim))
            pts[:, axis] = value
            for a, m in zip(others, mids):
                pts[:, a] = m.ravel()
            a_vec = np.zeros_like(pts)
            a_vec[:, axis] = side * piece_area
            pts_all.append(pts)
            a_all.append(a_vec)
    pts = np.concatenate(pts_all)
    a = np.concatenate(a_all)
    if dim == 3:
        return pts, a, np.cross(pts, a)
    return pts, a, pts[:, 0] * a[:, 1] - pts[:, 1] * a[:, 0]


@functools.lru_cache(maxsize=64)
def _subdivision_centroids(m: int) -> np.ndarray:
    """Centroids, in (u, v) along the edges ab and ac, of the m² triangles of the regular
    subdivision of a triangle into m steps per edge."""
    i, j = np.meshgrid(np.arange(m), np.arange(m), indexing="ij")
    up = (i + j) <= m - 1
    down = (i + j) <= m - 2
    u_up = (3 * i[up] + 1) / (3.0 * m)
    v_up = (3 * j[up] + 1) / (3.0 * m)
    u_dn = (3 * i[down] + 2) / (3.0 * m)
    v_dn = (3 * j[down] + 2) / (3.0 * m)
    return np.concatenate([np.stack([u_up, v_up], 1), np.stack([u_dn, v_dn], 1)])
