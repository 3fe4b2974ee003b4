"""Probes read inside the engine at the end of every step (issue 25, item 1), against the
definitions of mpsflow.probes on the same states: 2D and 3D, fixed and moving wall groups,
point and face probes, water-level gauges fixed and riding a group, forces on fixed and
moving groups. Tolerance 1e-12 relative: both sum the same terms in different orders (the
engine in its particle order, numpy pairwise), and the moving groups' placements differ by
rounding (the engine's from the prescribed motion, the Python one fitted to the particles)."""

import math

import numpy as np
import pytest

from mpsflow import load_case
from mpsflow.probes import ProbeSampler, force_columns, group_placement

pytest.importorskip("mpsflow._core")

#: relative agreement of the two evaluations (see the module doc)
REL = 1e-12


def _flap_2d():
    """A 2D box flap rolled θ_A = 8° about its centre (T = 0.4 s) in a 0.4 m tank: point and
    face probes on the flap and fixed, gauges fixed and on the flap, forces on the flap
    (moving) and the tank (fixed)."""
    return load_case({
        "case": {"name": "flap", "dim": 2},
        "tank": {"min": [0.0, 0.0], "max": [0.4, 0.5]},
        "fluid": [{"min": [0.0, 0.0], "max": [0.4, 0.3]}],
        "wall": [{"group": "flap", "min": [0.18, 0.1], "max": [0.22, 0.24]}],
        "motion": [{"group": "flap", "type": "sinusoid", "angle_amplitude": 8.0, "period": 0.4, "pivot": [0.2, 0.17]}],
        "numerics": {"l0": 0.02},
        "time": {"end": 0.06},
        "probes": {
            "pressure": [
                {"name": "on_flap", "position": [0.23, 0.2], "group": "flap"},
                {"name": "flap_face", "position": [0.23, 0.15], "group": "flap", "normal": [1.0, 0.0], "diameter": 0.03},
                {"name": "floor", "position": [0.1, 0.01]},
                {"name": "wall_face", "position": [0.39, 0.1], "normal": [-1.0, 0.0], "diameter": 0.04},
            ],
            "water_level": [{"name": "fixed", "x": 0.1}, {"name": "on_flap", "x": 0.3, "group": "flap"}],
            "force": [{"name": "flap", "group": "flap", "moment_about": [0.2, 0.17]},
                      {"name": "tank", "group": "tank", "moment_about": [0.0, 0.0]}],
        },
    })


def _box_3d():
    """3D: a box obstacle rolled about (1, 1, 0) through its centre (θ_A = 10°, T = 0.3 s) in
    a 0.4 m tank, l0 = 0.04 m, with probes of every kind on it and fixed."""
    pivot = [0.2, 0.2, 0.16]
    return load_case({
        "case": {"name": "roll3", "dim": 3},
        "tank": {"min": [0.0] * 3, "max": [0.4, 0.4, 0.4]},
        "fluid": [{"min": [0.0] * 3, "max": [0.4, 0.4, 0.28]}],
        "wall": [{"group": "box", "min": [0.12, 0.12, 0.08], "max": [0.28, 0.28, 0.24]}],
        "motion": [{"group": "box", "type": "sinusoid", "angle_amplitude": 10.0, "period": 0.3,
                    "axis": [1.0, 1.0, 0.0], "pivot": pivot}],
        "numerics": {"l0": 0.04},
        "time": {"end": 0.03},
        "probes": {
            "pressure": [
                {"name": "top", "position": [0.2, 0.2, 0.26], "group": "box"},
                {"name": "side_face", "position": [0.3, 0.2, 0.16], "group": "box", "normal": [1.0, 0.0, 0.0],
                 "diameter": 0.05},
                {"name": "floor", "position": [0.05, 0.05, 0.02]},
                {"name": "wall_face", "position": [0.38, 0.1, 0.1], "normal": [-1.0, 0.0, 0.0], "diameter": 0.06},
            ],
            "water_level": [{"name": "fixed", "x": 0.06, "y": 0.3}, {"name": "on_box", "x": 0.33, "y": 0.2, "group": "box"}],
            "force": [{"name": "box", "group": "box", "moment_about": pivot},
                      {"name": "tank", "group": "tank", "moment_about": [0.0, 0.0, 0.0]}],
        },
    })


def _scales(case, sampler, values):
    """Per value, the size a rounding error is relative to: the value itself, and for the
    components of a force probe at least the largest force (or moment) component of that
    probe, as a component that nearly cancels is the difference of large sums."""
    scale = np.abs(values).copy()
    n_p, n_l, _ = sampler.sizes
    width = len(force_columns(case)) // max(len(case.force_probes), 1)
    dim = case.dim
    for k in range(len(case.force_probes)):
        start = n_p + n_l + k * width
        f, m = slice(start, start + dim), slice(start + dim, start + width)
        scale[f] = np.maximum(scale[f], np.abs(values[f]).max())
        scale[m] = np.maximum(scale[m], np.abs(values[m]).max())
    return scale


@pytest.mark.parametrize("make", [_flap_2d, _box_3d], ids=["2d", "3d"])
def test_engine_probes_agree_with_the_python_definitions_at_every_step(make):
    """Every step's row of the engine (one step per call, so that the Python side reads the
    same state) against ProbeSampler.read on the particle arrays: to 1e-12 relative. The
    moving probes did move, the pressure probes are wet and the forces non-zero (so that the
    comparison compares something); the last row equals a reading of the state now."""
    from mpsflow import Simulation

    case = make()
    sim = Simulation(case)
    sampler = ProbeSampler(case, 0.0)
    sampler.attach(sim)
    start = sim.engine.read_probes()
    assert np.abs(start - sampler.read(sim)).max() <= REL * _scales(case, sampler, start).max()
    worst, steps = 0.0, 0
    while sim.time < case.end:
        sim.engine.advance(case.end, 1)
        rows = np.asarray(sim.engine.probe_rows())
        assert rows.shape == (1, 1 + sampler.sizes[0] + sampler.sizes[1] + sampler.sizes[2])
        assert rows[0, 0] == sim.time
        python = sampler.read(sim)
        engine = rows[0, 1:]
        err = np.abs(engine - python) / np.maximum(_scales(case, sampler, python), 1e-300)
        worst = max(worst, float(err.max()))
        steps += 1
    assert steps > 5
    assert worst <= REL, worst
    assert np.array_equal(sim.engine.read_probes(), engine)
    pressures, levels, forces = sampler.split(engine)
    assert np.all(pressures > 0.0)
    assert np.all(levels > case.tank_min[-1])
    assert np.abs(forces).max() > 1.0


@pytest.mark.parametrize("make,group", [(_flap_2d, "flap"), (_box_3d, "box")], ids=["2d", "3d"])
def test_engine_placement_is_the_rigid_fit_of_the_group(make, group):
    """The placement the engine reads moving probes with (from the prescribed motion) is the
    rigid fit of the group's particles (mpsflow.probes.group_placement) to 1e-12, after the
    group has turned; a group without motion has none."""
    from mpsflow import Simulation

    case = make()
    sim = Simulation(case)
    sim.engine.advance(case.end, 10**6)
    index = sim.particles.group_index(group)
    R, s = sim.engine.group_placement(index)
    R_fit, s_fit = group_placement(sim.particles, sim.positions, group)
    assert np.abs(R - R_fit).max() < 1e-12 and np.abs(s - s_fit).max() < 1e-12
    assert np.abs(R - np.eye(case.dim)).max() > 1e-3  # it did turn
    assert sim.engine.group_placement(sim.particles.group_index("tank")) is None


def test_run_writes_the_engine_readings_and_the_state_is_as_without_probes(tmp_path):
    """Simulation.run with the probes read by the engine, in calls of up to 25 steps: the
    pressure CSV's rows are, at every state the run passes between calls, the Python
    definitions' values to the CSV's 10 digits; one row per step (rate 0); the final state is
    bit for bit that of a run without outputs, and a later run without a writer reads no
    probes."""
    from mpsflow import Simulation

    case = _flap_2d()
    seen = []
    sim = Simulation(case)
    sampler = ProbeSampler(case, 0.0)
    sim.run(out_dir=tmp_path / "run", progress=False,
            before_chunk=lambda s: seen.append((s.time, sampler.read(s)[: sampler.sizes[0]])))
    plain = Simulation(case)
    plain.run(progress=False)
    for name in ("positions", "velocities", "pressure"):
        assert getattr(sim, name).tobytes() == getattr(plain, name).tobytes(), name
    lines = (tmp_path / "run" / "probes" / "pressure.csv").read_text().splitlines()
    table = np.array([[float(x) for x in ln.split(",")] for ln in lines[1:]])
    assert table.shape[0] == sim.step_count + 1
    assert len(seen) >= 2
    for t, values in seen:
        row = table[np.argmin(np.abs(table[:, 0] - t))]
        assert row[0] == pytest.approx(t, rel=1e-9)
        assert row[1:] == pytest.approx(values, rel=1e-9, abs=1e-9 * np.abs(values).max())
    assert sim.engine.probe_width == 0  # detached at the end of the run
    sim.engine.advance(math.inf, 2)
    assert np.asarray(sim.engine.probe_rows()).shape[0] == 0


def test_a_run_that_fails_mid_call_keeps_the_probe_rows_of_its_completed_steps(tmp_path):
    """A fluid particle thrown up out of the open top (as in tests/test_fault_injection.py)
    stops the run with `on_escape = "error"` in the middle of a call of several steps: the
    probe file still has one row per completed step, the start's and every step's but the
    failed one's, as when the probes were read one step per call."""
    from mpsflow import Simulation

    case = load_case({
        "case": {"name": "fault", "dim": 2},
        "tank": {"min": [0.0, 0.0], "max": [0.4, 0.3]},
        "fluid": [{"min": [0.0, 0.0], "max": [0.1, 0.2]}],
        "numerics": {"l0": 0.01, "on_escape": "error"},
        "time": {"end": 0.5, "output_interval": 0.02},
        "probes": {"pressure": [{"name": "floor", "position": [0.05, 0.01]}]},
    })
    speed = 0.75 * case.max_speed
    planted, call_starts = [], []

    def throw_up(sim):
        call_starts.append(sim.step_count)
        if planted or sim.step_count < 30:
            return
        v = sim.velocities.copy()
        fluid = np.flatnonzero(sim.kinds == 0)
        v[int(fluid[np.argmax(sim.positions[fluid].sum(axis=1))])] = [0.0, speed]
        sim.set_fluid_velocities(v)
        planted.append(sim.step_count)

    sim = Simulation(case)
    with pytest.raises(RuntimeError, match="left the domain"):
        sim.run(out_dir=tmp_path / "run", progress=False, before_chunk=throw_up)
    # the failing call (from step call_starts[-1]) completed steps before the one that failed
    assert planted and sim.step_count > call_starts[-1] + 1
    lines = (tmp_path / "run" / "probes" / "pressure.csv").read_text().splitlines()
    times = [float(ln.split(",")[0]) for ln in lines[1:]]
    assert len(times) == sim.step_count  # t = 0 and the steps 1 .. step_count − 1
    assert np.all(np.diff(times) > 0.0) and times[-1] < sim.time
