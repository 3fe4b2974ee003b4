"""``mpsflow compare``: variants of one case side by side (issue 4)."""

import csv

import numpy as np
import pytest

from mpsflow.case import load_case
from mpsflow.compare import (
    is_still_water,
    moving_average_residual,
    parse_value,
    parse_vary,
    variants,
)

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def test_values_parse_as_bool_int_float_then_string():
    assert parse_value("true") is True and parse_value("False") is False
    assert parse_value("3") == 3 and isinstance(parse_value("3"), int)
    assert parse_value("1e-3") == pytest.approx(1e-3) and isinstance(parse_value("0.5"), float)
    assert parse_value("hattori") == "hattori"


def test_vary_lists_give_their_cartesian_product_first_key_slowest():
    vary = parse_vary(["numerics.source=standard,mixed", "numerics.collision=true,false"])
    assert variants(vary) == [
        {"numerics.source": "standard", "numerics.collision": True},
        {"numerics.source": "standard", "numerics.collision": False},
        {"numerics.source": "mixed", "numerics.collision": True},
        {"numerics.source": "mixed", "numerics.collision": False},
    ]
    with pytest.raises(ValueError, match="given twice"):
        parse_vary(["numerics.l0=0.01", "numerics.l0=0.02"])
    with pytest.raises(ValueError, match="KEY=V1,V2"):
        parse_vary(["numerics.l0"])


def test_moving_average_residual_removes_a_ramp_and_keeps_a_two_sample_oscillation():
    """A centred mean over an odd window reproduces a linear signal exactly, so the residual
    of a ramp is zero; for ±a alternating, the 5-sample mean is ∓a/5 of the centre's sign, so
    the residual is ±0.8 a (exact arithmetic, rounding only)."""
    ramp = np.linspace(0.0, 1.0, 21)
    assert np.abs(moving_average_residual(ramp, 5)).max() < 1e-12
    a = 2.0
    alt = a * (-1.0) ** np.arange(21)
    res = moving_average_residual(alt, 5)
    assert len(res) == 17
    assert np.allclose(np.abs(res), 0.8 * a)


def test_still_water_detection(base, cases_dir):
    assert is_still_water(load_case(cases_dir / "hydrostatic_2d.toml"))
    assert not is_still_water(load_case(cases_dir / "dam_break_2d.toml"))
    moving = dict(base, fluid=[dict(base["fluid"][0], velocity=[0.1, 0.0])])
    assert not is_still_water(load_case(moving))
    narrow = dict(base, fluid=[dict(base["fluid"][0], max=[0.2, 0.3])])
    assert not is_still_water(load_case(narrow))


def test_compare_hydrostatic_variants_table_figures_and_a_failed_variant(tmp_path):
    """Four variants of the packaged still tank at l0 = 0.02 m to t = 0.2 s with the eq. (59)
    source (`hattori`, whose density feedback the calibration is about) on the KO96 operators
    with Dirichlet surface particles (the setting the calibration was measured in), two processes:
    calibrate_density true/false × max_iterations 1 (the PCG cannot converge in one
    iteration, so the engine stops at step 1) / 2000.

    Checks: one overlaid figure per probe, one snapshot per variant, the table's rows and
    columns, both one-iteration variants reported as failed while the others complete, and
    the calibrated density (docs/numerics.md, *Loop gain*) giving a smaller spatial RMS of
    p − ρ0 g (y_s − y) than ρ* = ρ0 n*/n0. Measured at l0 = 0.02 m, median over the samples
    0.01 ... 0.2 s: 5.4 % calibrated vs 61 % uncalibrated (at l0 = 0.01 m over 0.15 s:
    1.8 % vs 59 %, tests/test_physics.py).
    """
    pytest.importorskip("mpsflow._core")
    from mpsflow.cli import main

    out = tmp_path / "cmp"
    rc = main([
        "compare", "hydrostatic_2d",
        "--vary", "numerics.l0=0.02",
        "--vary", "numerics.source=hattori",
        "--vary", "numerics.operators=ko96",  # the calibration is the KO96 operators' (κ)
        "--vary", "numerics.ghost_air=false",
        "--vary", "numerics.calibrate_density=true,false",
        "--vary", "numerics.max_iterations=1,2000",
        "--until", "0.2", "--jobs", "2", "--out", str(out),
    ])
    assert rc == 1  # some variant failed: the command says so, the others still report

    probe_png = out / "probe_floor_mid.png"
    assert probe_png.read_bytes()[:8] == PNG_MAGIC
    snaps = sorted(out.glob("snapshot_*.png"))
    assert len(snaps) == 4 and all(p.read_bytes()[:8] == PNG_MAGIC for p in snaps)

    with open(out / "compare.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 4
    for col in (
        "numerics.calibrate_density", "numerics.max_iterations", "status",
        "floor_mid mean error", "floor_mid std / rho0 g H", "floor_mid hf / rho0 g H",
        "spatial rms median", "spatial rms end", "max speed [m/s]", "steps",
        "ppe iterations/step", "wall time [s]", "wall time/step [ms]",
    ):
        assert col in rows[0], col
    by = {(r["numerics.calibrate_density"], r["numerics.max_iterations"]): r for r in rows}
    for cal in ("true", "false"):
        bad, good = by[(cal, "1")], by[(cal, "2000")]
        assert bad["status"].startswith("failed: ") and "did not converge" in bad["status"]
        assert bad["spatial rms median"] == ""
        assert good["status"] == "ok"
        assert int(good["steps"]) > 0 and float(good["ppe iterations/step"]) > 1
        for col in ("floor_mid mean error", "floor_mid std / rho0 g H", "floor_mid hf / rho0 g H",
                    "spatial rms median", "max speed [m/s]"):
            assert np.isfinite(float(good[col])), (cal, col)
    calibrated = float(by[("true", "2000")]["spatial rms median"])
    plain = float(by[("false", "2000")]["spatial rms median"])
    assert calibrated < plain, (calibrated, plain)

    md = (out / "compare.md").read_text()
    assert md.count("failed: ") == 2 and "probe_floor_mid.png" in md
    assert md.count("\n| ") == 5  # header row and one row per variant


def test_a_misspelt_key_stops_before_anything_runs(tmp_path, capsys):
    from mpsflow.cli import main

    out = tmp_path / "cmp"
    assert main(["compare", "hydrostatic_2d", "--vary", "numerics.sorce=standard", "--out", str(out)]) == 2
    assert "did you mean numerics.source" in capsys.readouterr().err
    assert not out.exists()


def test_statistics_window_applies_to_the_max_speed(cases_dir):
    """`--from T`: the maximum speed is taken over the samples at t ≥ T like every other
    column (a start-up transient before T is not the still tank's speed); the probe's
    minimum and its share of samples below −0.1 ρ0 g H over the same samples."""
    from mpsflow.compare import VariantResult, _measures

    case = load_case(cases_dir / "hydrostatic_2d.toml")
    r = VariantResult(0, "v", {"numerics.source": "mixed"})
    r.times = [0.5, 1.0, 1.5, 2.0]
    r.probes = {"floor_mid": [2746.8] * 4}
    r.spatial_rms = [0.0] * 4
    r.max_speeds = [0.03, 0.004, 0.007, 0.005]
    r.steps = 4
    r.probes = {"floor_mid": [2746.8, -500.0, 2746.8, 1000.0]}
    row = _measures(r, case, True, 0.3, 2, 1.0)
    assert row["max speed [m/s]"] == 0.007
    # the negative-pressure columns: -500 Pa is below -0.1 rho0 g H (-294.3 Pa), 1 of 3 samples
    assert row["floor_mid min / rho0 g H"] == pytest.approx(-500.0 / 2943.0)
    assert row["floor_mid share below -0.1 rho0 g H"] == pytest.approx(1.0 / 3.0)
    assert _measures(r, case, True, 0.3, 2, 0.0)["max speed [m/s]"] == 0.03
