"""Geometry from triangle meshes, polygons and wall groups (issue 7): filling closed meshes
with fluid, wall and dummy layers on mesh and box surfaces, 2D boundaries from polygon files
and from mid-plane sections of meshes, the errors for meshes that cannot be used.

The meshes are made here with trimesh and written as STL/OBJ files next to the case file,
so that the whole path (file, loader, lattice) is exercised.
"""

import math

import numpy as np
import pytest

trimesh = pytest.importorskip("trimesh")

from mpsflow import CaseError, load_case  # noqa: E402
from mpsflow.geometry import DUMMY, FLUID, WALL, generate, lattice_offsets  # noqa: E402
from mpsflow.meshgeom import box_boundary, inside_cells, load_mesh, MeshError  # noqa: E402


def case3(tmp_path, fluid, wall=(), tank=((0.0, 0.0, 0.0), (1.2, 1.2, 1.2)), l0=0.1, **tank_extra):
    d = {
        "case": {"name": "m", "dim": 3},
        "tank": {"min": list(tank[0]), "max": list(tank[1]), **tank_extra},
        "fluid": list(fluid),
        "wall": list(wall),
        "numerics": {"l0": l0},
        "time": {"end": 0.1},
    }
    return d


def write_case(tmp_path, d):
    """The dict as a TOML file in tmp_path (mesh paths stay relative to it)."""
    from mpsflow.parameters import _toml

    lines = []
    for sec in ("case", "tank", "numerics", "time"):
        lines.append(f"[{sec}]")
        lines += [f"{k} = {_toml(v)}" for k, v in d[sec].items()]
    for sec in ("fluid", "wall"):
        for item in d.get(sec, []):
            lines.append(f"[[{sec}]]")
            lines += [f"{k} = {_toml(v)}" for k, v in item.items()]
    p = tmp_path / "case.toml"
    p.write_text("\n".join(lines) + "\n")
    return p


def winding_numbers(mesh, points):
    """Independent oracle: the generalised winding number Σ Ω_f / 4π of every point, with the
    solid angle Ω of each triangle from Van Oosterom & Strackee 1983 (IEEE Trans. Biomed. Eng.
    30, 125): tan(Ω/2) = a·(b×c) / (|a||b||c| + (a·b)|c| + (b·c)|a| + (c·a)|b|)."""
    tri = np.asarray(mesh.vertices)[np.asarray(mesh.faces)]
    out = np.zeros(points.shape[0])
    for start in range(0, points.shape[0], 500):
        p = points[start : start + 500, None, None, :]
        r = tri[None, :, :, :] - p  # (P, F, 3, 3)
        a, b, c = r[:, :, 0], r[:, :, 1], r[:, :, 2]
        la, lb, lc = (np.linalg.norm(x, axis=-1) for x in (a, b, c))
        num = np.einsum("pfi,pfi->pf", a, np.cross(b, c))
        den = (la * lb * lc + np.einsum("pfi,pfi->pf", a, b) * lc + np.einsum("pfi,pfi->pf", b, c) * la
               + np.einsum("pfi,pfi->pf", c, a) * lb)
        out[start : start + 500] = (2.0 * np.arctan2(num, den)).sum(axis=1) / (4.0 * math.pi)
    return out


# ----------------------------------------------------------------------------- fluid fill
@pytest.mark.parametrize("suffix", ["stl", "obj"])
def test_unit_cube_fills_exactly_on_an_aligned_lattice(tmp_path, suffix):
    """A unit cube whose faces lie on cell boundaries holds exactly (1/l0)³ cell centres."""
    trimesh.creation.box(bounds=[[0.1, 0.1, 0.1], [1.1, 1.1, 1.1]]).export(tmp_path / f"cube.{suffix}")
    d = case3(tmp_path, [{"mesh": f"cube.{suffix}"}])
    p = generate(load_case(write_case(tmp_path, d)))
    f = p.positions[p.kinds == FLUID]
    assert f.shape[0] == 1000
    assert f.min(axis=0) == pytest.approx([0.15] * 3) and f.max(axis=0) == pytest.approx([1.05] * 3)


@pytest.mark.parametrize("shift", [0.013, 0.05, 0.0777])
def test_unit_cube_off_the_lattice_within_one_layer(tmp_path, shift):
    """Shifted off the lattice, the count stays within one lattice layer of V/l0³: the
    surface area over l0² (issue 7)."""
    l0 = 0.1
    trimesh.creation.box(bounds=[[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]]).export(tmp_path / "cube.stl")
    d = case3(tmp_path, [{"mesh": "cube.stl", "translate": [shift, 0.5 * shift, 0.03]}])
    n = generate(load_case(write_case(tmp_path, d))).counts()["fluid"]
    assert abs(n - 1.0 / l0**3) <= 6.0 / l0**2


def test_sphere_from_stl_count_within_one_layer_and_exact_cells(tmp_path):
    """An icosphere of radius 0.5 m at l0 = 0.05 m: the count is within one lattice layer
    (area/l0²) of the sphere's V/l0³ (issue 7), and the cells are exactly those whose centre
    has winding number 1 by an independent solid-angle sum."""
    l0, r = 0.05, 0.5
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=r)
    sphere.apply_translation([0.6, 0.6, 0.6])
    sphere.export(tmp_path / "sphere.stl")
    case = load_case(write_case(tmp_path, case3(tmp_path, [{"mesh": "sphere.stl"}], l0=l0)))
    p = generate(case)
    fluid = p.positions[p.kinds == FLUID]
    n = fluid.shape[0]
    exact_volume = 4.0 / 3.0 * math.pi * r**3
    one_layer = 4.0 * math.pi * r**2 / l0**2
    assert abs(n - exact_volume / l0**3) <= one_layer
    assert abs(n - sphere.volume / l0**3) <= one_layer
    # every cell centre of the tank, classified by the solid-angle oracle
    ax = (np.arange(24) + 0.5) * l0
    centres = np.stack([g.ravel() for g in np.meshgrid(ax, ax, ax, indexing="ij")], axis=1)
    w = winding_numbers(sphere, centres)
    assert np.all((np.abs(w) < 1e-6) | (np.abs(w - 1.0) < 1e-6))
    expected = {tuple(x) for x in np.rint(centres[w > 0.5] / l0 * 2).astype(int)}
    got = {tuple(x) for x in np.rint(fluid / l0 * 2).astype(int)}
    assert got == expected


def test_inside_test_is_consistent_through_edges_and_vertices():
    """Columns through the box's edges and vertices (the box on lattice lines in projection):
    the half-open tie rules count each column once, so every column holds a whole number of
    crossings and the count is the box's cells, whatever side the ties go to."""
    b = box_boundary([0.0, 0.0, 0.0], [1.0, 1.0, 1.0])
    for origin in ([0.05] * 3, [-0.05, 0.0, 0.05], [0.0] * 3):
        inside = inside_cells(b, origin, 0.1, [-3] * 3, [14] * 3)
        per_axis = [np.unique(np.nonzero(inside.any(axis=tuple(i for i in range(3) if i != a)))[0]).size
                    for a in range(3)]
        assert inside.sum() == int(np.prod(per_axis))  # a full box of cells, no holes
        assert all(abs(p - 10) <= 1 for p in per_axis)  # 10 cells, ± the tied layer


# ----------------------------------------------------------------------------- errors
def test_open_mesh_refused_with_count_and_place(tmp_path):
    m = trimesh.creation.box(bounds=[[0.2, 0.2, 0.2], [0.8, 0.8, 0.8]])
    top = np.nonzero(m.triangles_center[:, 2] > 0.79)[0]
    m.update_faces(np.setdiff1d(np.arange(len(m.faces)), top[:1]))  # one triangle of the lid gone
    m.export(tmp_path / "open.stl")
    p = write_case(tmp_path, case3(tmp_path, [{"mesh": "open.stl"}]))
    with pytest.raises(CaseError) as e:
        load_case(p)
    msg = str(e.value)
    assert "fluid[0].mesh" in msg and "open.stl" in msg
    assert "not closed" in msg and "3 open edge(s)" in msg and "0.8" in msg


def test_inverted_mesh_refused(tmp_path):
    m = trimesh.creation.box(bounds=[[0.2, 0.2, 0.2], [0.8, 0.8, 0.8]])
    m.invert()
    m.export(tmp_path / "inverted.stl")
    d = case3(tmp_path, [{"min": [0, 0, 0], "max": [1.2, 1.2, 0.1]}], wall=[{"group": "w", "mesh": "inverted.stl"}])
    with pytest.raises(CaseError, match=r"wall\[0\].mesh.*inverted normals.*-0.216 m³"):
        load_case(write_case(tmp_path, d))


def test_missing_and_unreadable_mesh(tmp_path):
    with pytest.raises(CaseError, match="no such mesh file"):
        load_case(write_case(tmp_path, case3(tmp_path, [{"mesh": "nothere.stl"}])))
    (tmp_path / "junk.stl").write_text("solid nonsense\nthis is not a mesh\n")
    with pytest.raises(CaseError, match="junk.stl"):
        load_case(write_case(tmp_path, case3(tmp_path, [{"mesh": "junk.stl"}])))


def test_fluid_mesh_outside_tank_names_axis_and_bounds(tmp_path):
    trimesh.creation.box(bounds=[[0.2, 0.2, 0.9], [0.8, 0.8, 1.5]]).export(tmp_path / "high.stl")
    with pytest.raises(CaseError, match=r"fluid\[0\].mesh.*outside the tank on axis z.*\[0.9, 1.5\] m.*\[0, 1.2\] m"):
        load_case(write_case(tmp_path, case3(tmp_path, [{"mesh": "high.stl"}])))


def test_wall_mesh_far_off_the_domain_names_axis_and_bounds(tmp_path):
    trimesh.creation.box(bounds=[[5.0, 0.2, 0.2], [5.5, 0.8, 0.8]]).export(tmp_path / "far.stl")
    d = case3(tmp_path, [{"min": [0, 0, 0], "max": [1.2, 1.2, 0.2]}], wall=[{"group": "w", "mesh": "far.stl"}])
    with pytest.raises(CaseError, match=r"wall\[0\].mesh.*too far off the domain on axis x.*\[5, 5.5\] m"):
        load_case(write_case(tmp_path, d))


def test_mesh_schema_errors(tmp_path):
    trimesh.creation.box(bounds=[[0.2, 0.2, 0.2], [0.8, 0.8, 0.8]]).export(tmp_path / "b.stl")
    both = case3(tmp_path, [{"mesh": "b.stl", "min": [0, 0, 0], "max": [1, 1, 1]}])
    with pytest.raises(CaseError, match=r"fluid\[0\] has both a mesh and min/max"):
        load_case(write_case(tmp_path, both))
    neither = case3(tmp_path, [{"velocity": [0.0, 0.0, 0.0]}])
    with pytest.raises(CaseError, match=r"fluid\[0\].min is required \(or fluid\[0\].mesh\)"):
        load_case(write_case(tmp_path, neither))
    dup = case3(tmp_path, [{"min": [0, 0, 0], "max": [1, 1, 0.2]}], wall=[{"group": "tank", "mesh": "b.stl"}])
    with pytest.raises(CaseError, match=r"wall\[0\].group = \"tank\" is already used by the box tank"):
        load_case(write_case(tmp_path, dup))
    none = case3(tmp_path, [{"min": [0, 0, 0], "max": [1, 1, 0.2]}], walls=False)
    with pytest.raises(CaseError, match="no walls"):
        load_case(write_case(tmp_path, none))


def test_mesh_path_is_relative_to_the_case_file_and_kept_for_checkpoints(tmp_path, monkeypatch):
    sub = tmp_path / "case_dir"
    sub.mkdir()
    trimesh.creation.box(bounds=[[0.1, 0.1, 0.1], [0.5, 0.5, 0.5]]).export(sub / "part.stl")
    p = write_case(sub, case3(sub, [{"mesh": "part.stl"}]))
    monkeypatch.chdir(tmp_path)  # elsewhere: the path must still resolve against the file
    case = load_case(p)
    again = load_case(case.raw)  # what a checkpoint stores, loaded without the file's folder
    counts = generate(case).counts()
    assert counts["fluid"] == 64 and generate(again).counts() == counts


def test_thin_wall_without_cells_refused(tmp_path):
    trimesh.creation.box(bounds=[[0.56, 0.2, 0.0], [0.59, 0.8, 0.6]]).export(tmp_path / "plate.stl")
    d = case3(tmp_path, [{"min": [0, 0, 0], "max": [0.4, 1.2, 0.4]}], wall=[{"group": "plate", "mesh": "plate.stl"}])
    with pytest.raises(CaseError, match="wall group 'plate' has no wall particle"):
        generate(load_case(write_case(tmp_path, d)))


# ----------------------------------------------------------------------------- wall layers
def _by_cell(p, l0):
    keys = [tuple(k) for k in np.rint(p.positions / l0 * 2).astype(np.int64)]
    return dict(zip(keys, range(p.n)))


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("lid", [False, True])
def test_box_wall_group_reproduces_the_box_tank(dim, lid):
    """A [[wall]] box with the water inside, in place of the tank's own walls, gives the same
    fluid and wall particles with the same normals, and the same dummies except the box
    tank's outer corner dummies that are farther than re_max from every wall particle."""
    l0 = 0.01
    tmax = [0.07, 0.06, 0.05][:dim] if dim == 3 else [0.07, 0.06]
    fmax = tmax[:-1] + [0.03]
    base = {
        "case": {"name": "b", "dim": dim},
        "tank": {"min": [0.0] * dim, "max": tmax, "lid": lid},
        "fluid": [{"min": [0.0] * dim, "max": fmax}],
        "numerics": {"l0": l0},
        "time": {"end": 0.1},
    }
    box = generate(load_case(base))
    alt = dict(base, tank=dict(base["tank"], walls=False))
    top = tmax[-1] if lid else tmax[-1] + 0.5  # open top: the box reaches above the tank
    alt["wall"] = [{"group": "tank", "min": [0.0] * dim, "max": tmax[:-1] + [top], "fluid_side": "inside"}]
    if not lid:
        alt["tank"]["max"] = tmax[:-1] + [top]
    grp = generate(load_case(alt))
    a, b = _by_cell(box, l0), _by_cell(grp, l0)
    common = set(a) & set(b)
    assert np.array_equal(np.sort(box.positions[box.kinds == FLUID], axis=0), np.sort(grp.positions[grp.kinds == FLUID], axis=0))
    for k in common:
        i, j = a[k], b[k]
        if box.positions[i, -1] > tmax[-1]:
            continue  # open top: the box wall group goes on above the tank
        assert box.kinds[i] == grp.kinds[j], k
        if box.kinds[i] == WALL:
            assert np.allclose(box.normals[i], grp.normals[j], atol=1e-12), k
    below = [k for k in a if box.positions[a[k], -1] < tmax[-1]]
    walls = box.positions[box.kinds == WALL]
    for k in set(below) - set(b):
        d = np.linalg.norm(walls - box.positions[a[k]], axis=1).min()
        assert box.kinds[a[k]] == DUMMY and d >= load_case(base).re_max, k


def test_stl_obstacle_equals_box_obstacle(tmp_path):
    """The same box as an STL mesh and as [[wall]] min/max: identical particles."""
    lo, hi = [0.33, 0.41, 0.0], [0.62, 0.58, 0.27]
    trimesh.creation.box(bounds=[lo, hi]).export(tmp_path / "obstacle.stl")
    fluid = [{"min": [0, 0, 0], "max": [1.2, 1.2, 0.5]}]
    a = generate(load_case(write_case(tmp_path, case3(tmp_path, fluid, [{"group": "o", "mesh": "obstacle.stl"}], l0=0.05))))
    b = generate(load_case(case3(tmp_path, fluid, [{"group": "o", "min": lo, "max": hi}], l0=0.05)))
    assert a.counts() == b.counts()
    ka, kb = _by_cell(a, 0.05), _by_cell(b, 0.05)
    assert set(ka) == set(kb)
    for k in ka:
        i, j = ka[k], kb[k]
        assert a.kinds[i] == b.kinds[j] and a.group[i] == b.group[j]
        assert np.allclose(a.normals[i], b.normals[j], atol=1e-9)
    # triangles split the face areas differently between particles, but every face sum agrees
    for g in (0, 1):
        assert np.allclose(a.area[a.group == g].sum(axis=0), b.area[b.group == g].sum(axis=0), atol=1e-12)


def _sphere_obstacle_case(tmp_path, l0=0.05):
    s = trimesh.creation.icosphere(subdivisions=3, radius=0.3)
    s.apply_translation([0.6, 0.6, 0.6])
    s.export(tmp_path / "ball.stl")
    full = [{"min": [0, 0, 0], "max": [1.2, 1.2, 1.2]}]
    return load_case(write_case(tmp_path, case3(tmp_path, full, [{"group": "ball", "mesh": "ball.stl"}], l0=l0, lid=True)))


def test_sphere_obstacle_layers_normals_and_neighbourhoods(tmp_path):
    """A ball submerged in a full tank: no fluid inside it; wall particles within l0 of its
    surface, normals unit and pointing out of the ball (into the water) within the lattice's
    angular resolution; every wall particle has the full neighbourhood of a perfect lattice
    within re_max; the area vectors point into the water and, the surface being closed, they
    and their moments sum to zero (to rounding)."""
    case = _sphere_obstacle_case(tmp_path)
    p = generate(case)
    l0, c = case.l0, np.array([0.6, 0.6, 0.6])
    g = p.group_index("ball")
    assert p.group_names == ("tank", "ball") and g == 1
    fluid = p.positions[p.kinds == FLUID]
    assert np.linalg.norm(fluid - c, axis=1).min() > 0.3 - 0.5 * l0
    ball = (p.group == g) & (p.kinds == WALL)
    r = np.linalg.norm(p.positions[ball] - c, axis=1)
    assert r.max() < 0.3 and r.min() >= 0.3 - l0 - 1e-3  # within l0 of the faceted surface
    radial = (p.positions[ball] - c) / r[:, None]
    n = p.normals[ball]
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0)
    assert np.einsum("ij,ij->i", n, radial).min() > math.cos(math.radians(46))
    perfect = len(lattice_offsets(3, case.re_max / l0))
    x = p.positions[ball]
    d2 = ((x[:, None, :] - p.positions[None, :, :]) ** 2).sum(axis=2)
    counts = ((d2 < case.re_max**2) & (d2 > 1e-20)).sum(axis=1)
    assert np.all(counts == perfect)
    assert np.abs(p.area[p.group == g].sum(axis=0)).max() < 1e-12
    assert np.abs(p.area_moment[p.group == g].sum(axis=0)).max() < 1e-12
    held = np.linalg.norm(p.area[ball], axis=1) > 0
    assert np.all(np.einsum("ij,ij->i", p.area[ball][held], radial[held]) > 0.0)  # into the water
    assert np.all(p.group[p.kinds == FLUID] == -1)


def test_obstacle_on_the_floor_not_wetted_below(tmp_path):
    """A box standing on the tank floor: its bottom layer and the floor under it have no
    fluid-side neighbour and become dummy; its area vectors cover the wetted faces only."""
    l0 = 0.05
    lo, hi = [0.3, 0.3, 0.0], [0.6, 0.8, 0.3]
    d = case3(tmp_path, [{"min": [0.7, 0, 0], "max": [1.2, 1.2, 0.5]}], [{"group": "o", "min": lo, "max": hi}], l0=l0)
    p = generate(load_case(d))
    o = p.group_index("o")
    ow = (p.group == o) & (p.kinds == WALL)
    zs = p.positions[ow][:, 2]
    inner = (p.positions[:, 0] > 0.35) & (p.positions[:, 0] < 0.55) & (p.positions[:, 1] > 0.35) & (p.positions[:, 1] < 0.75)
    assert not np.any(ow & inner & (p.positions[:, 2] < 0.05))  # bottom layer, away from the edges
    floor_under = (p.group == 0) & inner & (p.positions[:, 2] < 0)
    assert floor_under.any() and np.all(p.kinds[floor_under] == DUMMY)
    assert zs.min() == pytest.approx(0.025)
    a = p.area[ow].sum(axis=0)
    top = (hi[0] - lo[0]) * (hi[1] - lo[1])
    assert a == pytest.approx([0.0, 0.0, top], abs=1e-12)
    assert np.abs(p.area[ow][:, 0]).sum() == pytest.approx(2 * (hi[1] - lo[1]) * hi[2], rel=1e-12)
    floor = (p.group == 0) & (p.kinds == WALL) & (p.positions[:, 2] < 0)
    assert p.area[floor][:, 2].sum() == pytest.approx(1.2 * 1.2 - top, rel=1e-12)


def test_fluid_overlapping_an_obstacle_is_cut_out(tmp_path):
    d = case3(tmp_path, [{"min": [0, 0, 0], "max": [1.2, 1.2, 0.6]}], [{"group": "o", "min": [0.4, 0.4, 0.2], "max": [0.8, 0.8, 1.0]}])
    p = generate(load_case(d))
    f = p.positions[p.kinds == FLUID]
    inside = np.all((f > [0.4, 0.4, 0.2]) & (f < [0.8, 0.8, 1.0]), axis=1)
    assert not inside.any()
    assert p.counts()["fluid"] == 12 * 12 * 6 - 4 * 4 * 4
    keys = np.rint(p.positions / 0.05).astype(np.int64)
    assert np.unique(keys, axis=0).shape[0] == p.n  # one particle per lattice cell


def test_mesh_tank_of_any_shape(tmp_path):
    """A cylinder as the tank (water inside it, tank.walls = false), filled by a box block:
    the fluid is clipped to the cylinder, walls surround it."""
    cyl = trimesh.creation.cylinder(radius=0.5, height=1.0, sections=48)
    cyl.apply_translation([0.6, 0.6, 0.5])
    cyl.export(tmp_path / "cylinder.stl")
    d = case3(tmp_path, [{"min": [0, 0, 0], "max": [1.2, 1.2, 0.4]}],
              [{"group": "vessel", "mesh": "cylinder.stl", "fluid_side": "inside"}], l0=0.05, walls=False)
    case = load_case(write_case(tmp_path, d))
    p = generate(case)
    assert p.group_names == ("vessel",)
    f = p.positions[p.kinds == FLUID]
    rr = np.linalg.norm(f[:, :2] - 0.6, axis=1)
    assert rr.max() < 0.5
    expected = trimesh.load(tmp_path / "cylinder.stl").volume * 0.4 / case.l0**3
    one_layer = (2 * math.pi * 0.5 * 0.4 + math.pi * 0.25) / case.l0**2
    assert abs(f.shape[0] - expected) <= one_layer
    w = p.positions[p.kinds == WALL]
    wr = np.linalg.norm(w[:, :2] - 0.6, axis=1)
    side = (w[:, 2] > 0.05) & (w[:, 2] < 0.95)
    assert np.all(wr[side] > 0.5 - 0.05) and np.all(wr[side] < 0.5 + case.l0 + 1e-9)


def test_mesh_loader_checks_directly(tmp_path):
    m = trimesh.creation.icosphere(subdivisions=1)
    m.export(tmp_path / "s.stl")
    b = load_mesh(tmp_path / "s.stl", scale=0.5, translate=[1.0, 0.0, 0.0])
    assert b.volume == pytest.approx(m.volume * 0.125)
    assert b.bounds[0][0] == pytest.approx(1.0 - 0.5 * m.bounds[1][0])
    with pytest.raises(MeshError, match="no such mesh file"):
        load_mesh(tmp_path / "missing.stl")


# ----------------------------------------------------------------------------- 2D boundaries
def case2(fluid, wall=(), l0=0.02):
    return {
        "case": {"name": "m2", "dim": 2},
        "tank": {"min": [0.0, 0.0], "max": [1.0, 1.0]},
        "fluid": list(fluid),
        "wall": list(wall),
        "numerics": {"l0": l0},
        "time": {"end": 0.1},
    }


def _same_particles(a, b, l0):
    assert a.counts() == b.counts()
    ka, kb = _by_cell(a, l0), _by_cell(b, l0)
    assert set(ka) == set(kb)
    for k in ka:
        assert a.kinds[ka[k]] == b.kinds[kb[k]] and a.group[ka[k]] == b.group[kb[k]]


def test_2d_section_of_an_extruded_box_equals_the_box(tmp_path):
    """A box extruded along z, as an STL, in a 2D case: its mid-z section is the rectangle, so
    fluid filled from it and an obstacle built on it give exactly the particles of the box."""
    lo, hi = [0.215, 0.3], [0.605, 0.52]  # no face through a cell centre (ties)
    trimesh.creation.box(bounds=[lo + [-0.1], hi + [0.3]]).export(tmp_path / "bar.stl")
    a = generate(load_case(case2([{"mesh": str(tmp_path / "bar.stl")}])))
    b = generate(load_case(case2([{"min": lo, "max": hi}])))
    _same_particles(a, b, 0.02)
    full = [{"min": [0.0, 0.0], "max": [1.0, 0.7]}]
    a = generate(load_case(case2(full, [{"group": "o", "mesh": str(tmp_path / "bar.stl")}])))
    b = generate(load_case(case2(full, [{"group": "o", "min": lo, "max": hi}])))
    _same_particles(a, b, 0.02)


@pytest.mark.parametrize("source", ["polygon_ccw", "polygon_cw", "cylinder"])
def test_2d_disk_count_within_one_layer(tmp_path, source):
    """A disk of radius 0.3 m at l0 = 0.02 m from a 256-gon file (either winding: a list of
    points is oriented on reading) or from the section of a 256-sided cylinder: the fluid
    count is π r²/l0² within one lattice layer (2π r/l0), and all three give the same cells."""
    r, c, l0, n = 0.3, 0.5, 0.02, 256
    ang = 2.0 * math.pi * np.arange(n) / n
    pts = np.c_[c + r * np.cos(ang), c + r * np.sin(ang)]
    if source == "cylinder":
        m = trimesh.creation.cylinder(radius=r, height=0.1, sections=n)
        m.apply_translation([c, c, 0.0])
        path = tmp_path / "disk.stl"
        m.export(path)
    else:
        path = tmp_path / "disk.csv"
        np.savetxt(path, pts if source == "polygon_ccw" else pts[::-1], delimiter=",", header="x, y [m]")
    p = generate(load_case(case2([{"mesh": str(path)}], l0=l0)))
    count = int((p.kinds == FLUID).sum())
    assert abs(count - math.pi * r * r / l0**2) <= 2.0 * math.pi * r / l0
    # the same cells as the exact disk of the inscribed 256-gon, point by point
    x = p.positions[p.kinds == FLUID] - c
    rad = np.hypot(x[:, 0], x[:, 1])
    assert rad.max() < r and np.sum(rad < r * math.cos(math.pi / n) - 1e-9) >= count - 2 * n // 8


def test_2d_mesh_errors_name_what_is_wrong(tmp_path):
    box = trimesh.creation.box(bounds=[[0.2, 0.2, 0.0], [0.6, 0.6, 0.1]])
    open_mesh = box.copy()
    open_mesh.update_faces(np.arange(len(open_mesh.faces)) != 3)
    open_mesh.export(tmp_path / "open.stl")
    with pytest.raises(CaseError, match=r"open.stl: not closed \(not watertight\): 3 open edge"):
        load_case(case2([{"mesh": str(tmp_path / "open.stl")}]))
    inverted = box.copy()
    inverted.invert()
    inverted.export(tmp_path / "inv.stl")
    with pytest.raises(CaseError, match=r"inv.stl: inverted normals"):
        load_case(case2([{"mesh": str(tmp_path / "inv.stl")}]))
    (tmp_path / "bad.csv").write_text("0.1, 0.1\n0.5, 0.1\n0.5, oops\n")
    with pytest.raises(CaseError, match=r"bad.csv: line 3: expected two numbers x, y"):
        load_case(case2([{"mesh": str(tmp_path / "bad.csv")}]))
    (tmp_path / "two.csv").write_text("0.1 0.1\n0.5 0.1\n")
    with pytest.raises(CaseError, match=r"two.csv: a polygon needs at least 3 vertices, the file has 2"):
        load_case(case2([{"mesh": str(tmp_path / "two.csv")}]))
    (tmp_path / "far.csv").write_text("2.1 0.1\n2.5 0.1\n2.5 0.4\n")
    with pytest.raises(CaseError, match=r"fluid\[0\].mesh = \"far.csv\" lies outside the tank on axis x: its bounds are \[2.1, 2.5\] m"):
        load_case(case2([{"mesh": str(tmp_path / "far.csv")}]))


def test_2d_section_plane_from_section_z(tmp_path):
    """A cone (base radius 0.4 m at z = 0, apex at z = 0.2 m) cut at section_z = 0.05 m is a disk
    of radius 0.3 m, at the default mid-height a disk of 0.2 m: each fluid count is π r²/l0²
    within one lattice layer (2π r/l0), and the two differ."""
    l0, n = 0.02, 256
    m = trimesh.creation.cone(radius=0.4, height=0.2, sections=n)
    m.apply_translation([0.5, 0.5, 0.0])
    m.export(tmp_path / "cone.stl")
    counts = {}
    for z, r in ((0.05, 0.3), (None, 0.2)):
        item = {"mesh": str(tmp_path / "cone.stl")}
        if z is not None:
            item["section_z"] = z
        p = generate(load_case(case2([item], l0=l0)))
        counts[z] = int((p.kinds == FLUID).sum())
        assert abs(counts[z] - math.pi * r * r / l0**2) <= 2.0 * math.pi * r / l0, (z, counts[z])
    assert counts[0.05] > counts[None]


def test_2d_section_z_errors_name_what_is_wrong(tmp_path):
    trimesh.creation.box(bounds=[[0.2, 0.2, 0.0], [0.6, 0.6, 0.1]]).export(tmp_path / "bar.stl")
    with pytest.raises(CaseError, match=r"bar.stl: section_z = 0.3 m is outside the mesh's z-range \[0, 0.1\] m"):
        load_case(case2([{"mesh": str(tmp_path / "bar.stl"), "section_z": 0.3}]))
    with pytest.raises(CaseError, match=r"fluid\[0\].section_z is set but fluid\[0\] is a box"):
        load_case(case2([{"min": [0.2, 0.2], "max": [0.4, 0.4], "section_z": 0.05}]))
    (tmp_path / "tri.csv").write_text("0.2 0.2\n0.6 0.2\n0.4 0.5\n")
    with pytest.raises(CaseError, match=r"tri.csv: section_z applies to a triangle mesh, not to a polygon file"):
        load_case(case2([{"mesh": str(tmp_path / "tri.csv"), "section_z": 0.05}]))
    with pytest.raises(MeshError, match=r"section_z applies to a 2D case \(this one is 3D\)"):
        load_mesh(tmp_path / "bar.stl", section_z=0.05)
