"""Fluidity: the discrete water must flow under slow shear, not spring back like a solid.

References (mpsflow.flowchecks): the steady Euler vortex ψ = (U/k) sin kx sin ky in an open
square pool (vorticity 2k²ψ is a function of ψ, so the exact flow is steady; viscous decay
e^(−2νk²t) < 1e-5 over the 0.1 s measured), and the first standing sloshing mode of linear
theory, ω² = g k tanh(kh) (Lamb 1932, art. 228). docs/numerics.md, *Shear response*, has the
measurements behind the xfail marks.
"""

import numpy as np
import pytest

from mpsflow.flowchecks import box_vortex, standing_wave

# Coarse spacing (20 particles across the box) and 0.1 s (the flow turns over in ~8 s and the
# particles move 0.25 l0): a fluid keeps its angular momentum; 10 % allows for the wall layer
# at this spacing.
VORTEX_KEEP = 0.9


@pytest.mark.xfail(strict=True, reason=(
    "default scheme (Wendland kernel, rv = 2 l0, corrected force): the lattice still resists "
    "shear, the vortex's angular momentum is 0.91 of its start after 0.05 s and 0.72 at 0.1 s, "
    "with or without the correction (with the earlier quadratic kernel 0.45 and -0.01); "
    "docs/numerics.md, Shear response"))
def test_box_vortex_keeps_its_angular_momentum_default_scheme():
    r = box_vortex(l0=0.02, t_end=0.1)
    assert r["ratio"].min() >= VORTEX_KEEP, r["ratio"]


@pytest.mark.xfail(strict=True, reason=(
    "the quadratic kernel (rv = 1.5 l0, the earlier default) makes the particle lattice "
    "elastic: 0.45 after 0.05 s, -0.01 at 0.1 s; docs/numerics.md, Shear response"))
def test_box_vortex_keeps_its_angular_momentum_quadratic_kernel():
    r = box_vortex(l0=0.02, t_end=0.1, numerics={"variational_kernel": "quadratic", "re_variational": 1.5})
    assert r["ratio"].min() >= VORTEX_KEEP, r["ratio"]


def test_box_vortex_keeps_its_angular_momentum_ko96_operators():
    """The check can pass: KO96's operators with a Dirichlet free surface keep the vortex
    (measured 0.99 and 0.94 at 0.05 and 0.1 s)."""
    r = box_vortex(l0=0.02, t_end=0.1, numerics={"operators": "ko96", "ghost_air": False})
    assert r["ratio"].min() >= VORTEX_KEEP, r["ratio"]
    assert r["ratio"].max() <= 1.0 / VORTEX_KEEP, r["ratio"]


# 5 % on the period over the first one and a half periods at l0 = 0.02 m (25 spacings per
# depth); issue 3 asks 3 % at l0 = 0.005 m.
WAVE_PERIOD_TOL = 0.05


def test_standing_wave_period_default_scheme():
    """Measured 1.156 s against 1.182 s over 1.5 periods (-2.2 %); without the corrected force
    (`variational_correction = false`) 1.105 s (-6.5 %, fails); with the earlier quadratic
    kernel 0.82 s (-31 %); docs/numerics.md, Shear response, Corrected variational force."""
    r = standing_wave(l0=0.02, periods=1.5)
    assert np.isfinite(r["period_measured"])
    assert abs(r["period_measured"] / r["period"] - 1.0) <= WAVE_PERIOD_TOL, (r["period_measured"], r["period"])


# The variational operators with a Wendland C2 kernel of radius 3 l0 (docs/numerics.md,
# *Shear response*): the lattice's shear stiffness no longer shows.
WENDLAND = {"variational_kernel": "wendland", "re_variational": 3.0}


def test_box_vortex_keeps_its_angular_momentum_wendland_kernel():
    """Measured 1.00 and 0.99 at 0.05 and 0.1 s."""
    r = box_vortex(l0=0.02, t_end=0.1, numerics=WENDLAND)
    assert r["ratio"].min() >= VORTEX_KEEP, r["ratio"]
    assert r["ratio"].max() <= 1.0 / VORTEX_KEEP, r["ratio"]


def test_standing_wave_period_wendland_kernel():
    """Measured 1.173 s against 1.182 s over 2.5 periods (-0.7 %)."""
    r = standing_wave(l0=0.02, periods=1.5, numerics=WENDLAND)
    assert abs(r["period_measured"] / r["period"] - 1.0) <= WAVE_PERIOD_TOL, (r["period_measured"], r["period"])
