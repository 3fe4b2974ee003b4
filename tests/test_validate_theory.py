"""Checks against theory (issue 7): the piston wave maker's wave height against linear
wavemaker theory and the sway tank's first-mode resonance period, as cases of
`mpsflow validate` (`wave_maker_2d`, `sway_resonance_2d`).

First the theory and the measuring tools are checked against known answers without the
engine: the dispersion relation and the group velocity in their shallow and deep limits,
Biesel's piston transfer function in its limits and in its two written forms, the evanescent
root, the linear sway response in its quasi-static limit, the harmonic fit, the parabola
vertex and the gauge windows. Then both quick cases run once through the command line: the
report, figures and time series must exist, the exit status must agree with the table, and
each case must PASS — a case whose physics misses its quick tolerance is marked
xfail(strict=True) with the number measured, so that it fails this file once it passes.
"""

import math
import re

import numpy as np
import pytest

from mpsflow import validate as V

G = 9.81

# --------------------------------------------------------------------------- theory, no engine


@pytest.mark.parametrize("period,depth", [(1.2, 0.5), (1.2, 0.48), (0.5, 2.0), (10.0, 0.1)])
def test_wave_number_solves_the_dispersion_relation(period, depth):
    w = 2 * math.pi / period
    k = V.wave_number(w, depth, G)
    assert w * w == pytest.approx(G * k * math.tanh(k * depth), rel=1e-12)


def test_wave_number_and_group_velocity_limits():
    """Shallow water (kh ≪ 1): k = ω/√(gh), c_g = √(gh); deep water: k = ω²/g, c_g = c/2."""
    w, h = 2 * math.pi / 20.0, 0.05
    assert V.wave_number(w, h, G) == pytest.approx(w / math.sqrt(G * h), rel=1e-3)
    assert V.group_velocity(w, h, G) == pytest.approx(math.sqrt(G * h), rel=1e-3)
    w, h = 2 * math.pi / 0.5, 10.0
    assert V.wave_number(w, h, G) == pytest.approx(w * w / G, rel=1e-12)
    assert V.group_velocity(w, h, G) == pytest.approx(0.5 * G / w, rel=1e-9)


def test_piston_transfer_function_forms_and_limits():
    """H/S = 2 (cosh 2kh − 1)/(sinh 2kh + 2kh) = 4 sinh² kh/(sinh 2kh + 2kh) (Dean & Dalrymple
    1991, sec. 6.2); → kh in shallow water, → 2 in deep water."""
    for kh in (0.05, 0.5, 1.5337, 3.0):
        assert V.piston_height_to_stroke(kh) == pytest.approx(
            4 * math.sinh(kh) ** 2 / (math.sinh(2 * kh) + 2 * kh), rel=1e-12)
    assert V.piston_height_to_stroke(1e-3) == pytest.approx(1e-3, rel=1e-3)
    assert V.piston_height_to_stroke(20.0) == pytest.approx(2.0, rel=1e-12)
    # the packaged flume: h = 0.5 m, T = 1.2 s, S = 0.05 m -> k = 3.0675 1/m, H = 0.0708 m
    k = V.wave_number(2 * math.pi / 1.2, 0.5, G)
    assert k == pytest.approx(3.0675, abs=1e-4)
    assert 0.05 * V.piston_height_to_stroke(k * 0.5) == pytest.approx(0.07084, abs=1e-5)


def test_evanescent_root():
    """ω² = −g k₁ tan(k₁ h) with k₁ h in (π/2, π)."""
    w, h = 2 * math.pi / 1.2, 0.5
    k1 = 1.0 / V.evanescent_decay_length(w, h, G)
    assert math.pi / 2 < k1 * h < math.pi
    assert w * w == pytest.approx(-G * k1 * math.tan(k1 * h), rel=1e-10)


def test_sway_response_quasi_static_and_resonant():
    """Slow sway tilts the surface quasi-statically, η = (ẍ₀/g)(L/2 − x): amplitude a ω²|L/2 − x|/g;
    near T1 the undamped response grows without bound, and it is the first mode's
    a ω² (4/π) tanh(kh) cos(kx)/|ω1² − ω²| there."""
    L, h, a = 1.73, 0.6, 0.01
    T = 60.0
    w2 = (2 * math.pi / T) ** 2
    for x in (0.0, 0.05, 0.4):
        assert V.sway_linear_response(a, T, L, h, x, G, modes=400) == pytest.approx(a * w2 * abs(L / 2 - x) / G, rel=2e-3)
    T1 = V.sloshing_period(L, h, G)
    k = math.pi / L
    near = V.sway_linear_response(a, 1.001 * T1, L, h, 0.0, G)
    w2 = (2 * math.pi / (1.001 * T1)) ** 2
    first = a * w2 * (4 / math.pi) * math.tanh(k * h) / abs((2 * math.pi / T1) ** 2 - w2)
    assert near > 100 * a
    assert near == pytest.approx(first, rel=0.01)
    assert math.isinf(V.sway_linear_response(a, T1, L, h, 0.0, G)) or V.sway_linear_response(a, T1, L, h, 0.0, G) > 1e6 * a


def test_sway_tank_period():
    """The packaged tank, L = 1.73 m, h = 0.6 m: T1 = 1.6678 s (issue 7's case file)."""
    assert V.sloshing_period(1.73, 0.6, G) == pytest.approx(1.6678, abs=1e-4)


# --------------------------------------------------------------------------- measuring tools


def test_harmonic_amplitude_ignores_mean_second_harmonic_and_other_frequencies():
    T = 1.2
    w = 2 * math.pi / T
    t = np.arange(0.0, 3 * T, 0.01)
    y = 0.5 + 0.035 * np.cos(w * t + 0.7) + 0.004 * np.cos(2 * w * t) + 0.01 * np.sin(3.3 * w * t)
    amp, mean = V.harmonic_amplitude(t, y, w)
    assert amp == pytest.approx(0.035, abs=5e-4)
    assert mean == pytest.approx(0.5, abs=5e-4)
    # whole periods without the off-frequency term: exact to rounding
    amp, mean = V.harmonic_amplitude(t, 0.5 + 0.035 * np.cos(w * t + 0.7) + 0.004 * np.cos(2 * w * t), w)
    assert amp == pytest.approx(0.035, abs=1e-6)


def test_crest_to_trough():
    t = np.arange(0.0, 4.0, 0.001)
    h = V.crest_to_trough(t, 0.3 * np.sin(2 * math.pi * t), 0.5, 1.0, 3)
    assert np.allclose(h, 0.6, atol=1e-5)


def test_parabola_peak():
    x = np.array([1.0, 1.1, 1.2, 1.3, 1.4])
    y = 2.0 - 3.0 * (x - 1.23) ** 2
    xv, yv = V.parabola_peak(x, y)
    assert xv == pytest.approx(1.23, abs=1e-12) and yv == pytest.approx(2.0, abs=1e-12)
    assert all(math.isnan(v) for v in V.parabola_peak(x, x))          # largest at an end
    assert all(math.isnan(v) for v in V.parabola_peak(x, [1, 2, np.nan, 2, 1]))


def test_gauge_window():
    """start = ramp + x/c_g + margin T; end at most ``periods`` periods, before the reflection."""
    start, end, n = V.gauge_window(2.0, 2.4, 1.2, 1.0, 12.0, 1.0, 1.0, 3)
    assert (start, end, n) == pytest.approx((5.6, 9.2, 3))
    # a short flume: reflection back at x = 2 m at (12 − 2)/1 − 1.2 = 8.8 s -> two whole periods
    start, end, n = V.gauge_window(2.0, 2.4, 1.2, 1.0, 6.0, 1.0, 1.0, 5)
    assert n == 2 and end == pytest.approx(5.6 + 2.4)


@pytest.mark.parametrize("name,issue", [("wave_maker", {"height_error": 0.10}), ("sway_resonance", {"period_error": 0.05})])
def test_tolerances_are_the_issues_and_quick_follows_the_rule(name, issue):
    """Full tolerances: issue 7 (10 % wave height, 5 % resonance period). Quick = full ×
    l0_quick / l0_full, the rule of every validation case."""
    ref = V.load_reference(name)
    assert ref["tolerance_full"] == issue
    assert ref["full"]["l0"] == ref["l0_full"] and ref["quick"]["l0"] == ref["l0_quick"]
    ratio = ref["l0_quick"] / ref["l0_full"]
    for k, v in issue.items():
        assert ref["tolerance_quick"][k] == pytest.approx(v * ratio, rel=1e-9)


def test_sway_sweep_spans_fifteen_percent_and_is_small():
    ref = V.load_reference("sway_resonance")
    for mode in ("quick", "full"):
        f = ref[mode]["period_factors"]
        assert min(f) == pytest.approx(0.85) and max(f) == pytest.approx(1.15) and 1.0 in f
        assert np.all(np.diff(f) > 0)
    assert ref["amplitude"] / ref["length"] < 0.01  # small: under 1 % of the tank length


def test_theory_cases_are_known_to_the_command():
    from mpsflow.cli import build_parser

    assert set(V.THEORY_CASES) == {"wave_maker_2d", "sway_resonance_2d"}
    args = build_parser().parse_args(["validate", "--only", "wave_maker_2d", "sway_resonance_2d"])
    assert args.only == ["wave_maker_2d", "sway_resonance_2d"]


# --------------------------------------------------------------------------- the quick runs

@pytest.fixture(scope="module")
def quick_theory(tmp_path_factory):
    """`mpsflow validate --quick --only wave_maker_2d sway_resonance_2d --out DIR`, once."""
    pytest.importorskip("mpsflow._core")
    from mpsflow.cli import main

    out = tmp_path_factory.mktemp("validation_theory")
    code = main(["validate", "--quick", "--only", *V.THEORY_CASES, "--out", str(out)])
    text = (out / "report.md").read_text(encoding="utf-8")
    rows = [m.groups() for m in (re.match(r"^\| ([a-z0-9_]+) \| (.+?) \| (.+?) \| (.+?) \| (PASS|FAIL|info) \|$", line)
                                 for line in text.splitlines()) if m]
    return code, out, text, rows


def test_quick_report_figures_series_and_exit_status(quick_theory):
    code, out, text, rows = quick_theory
    assert text.startswith("# mpsflow validation report (quick)")
    assert "--only wave_maker_2d sway_resonance_2d" in text
    assert {r[0] for r in rows} == set(V.THEORY_CASES)
    for name in V.THEORY_CASES:
        assert (out / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
        assert f"]({name}.png)" in text
        assert (out / f"{name}.csv").read_text().startswith("t_s,"), name
    any_fail = any(r[4] == "FAIL" for r in rows)
    assert code == (1 if any_fail else 0)


# Quick cases whose physics misses the quick tolerance, with what was measured (runs that
# start from still water are chaotic: the digits change with the engine, the failure is not
# expected to).
FAILING: dict = {}
# Both passed the quick run on 2026-12-13 once the packaged sway tank and flume took the
# Wendland kernel (variational_kernel = "wendland", re_variational = 3): piston wave height
# 10-15 % below Biesel's (quick tolerance 25 %), sway resonance 1.26 % from T1 (12.5 %). With
# the default kernel they failed (H 83-89 % low; no resonance peak): docs/validation.md.


@pytest.mark.parametrize(
    "name",
    [pytest.param(n, marks=pytest.mark.xfail(strict=True, reason=FAILING[n])) if n in FAILING else n for n in V.THEORY_CASES],
)
def test_quick_theory_case_passes(quick_theory, name):
    _, _, _, rows = quick_theory
    mine = [r for r in rows if r[0] == name]
    failing = [f"{r[1]} = {r[2]} (tolerance {r[3]})" for r in mine if r[4] == "FAIL"]
    assert any(r[4] == "PASS" for r in mine) and not failing, "; ".join(failing)
