"""The pressure projection's loop gain on a stretched lattice, by Fourier analysis.

    python tools/projection_symbol.py [--rv 3.0] [--re-lap 3.1]

One step's projection maps a divergent velocity error e to e − G L⁻¹ D e: D the sources'
divergence, L the PPE's KO96 Laplacian, G the pressure force. On an infinite square lattice
of spacing l0 stretched by (sx, sy) (the elliptical drop's lattice, sx sy = 1) every operator
acts on a Fourier mode exp(i k·x) as a symbol, and the loop multiplies the mode's divergent
part by 1 − μ(k) with

    μ(k) = D(k) G(k) / L(k),   g(k) = (1/C) Σ_j ψ(|r_j|) sin(k·r_j) r̂_j,
    G(k) = i M⁻¹ g (corrected force) or i g,   D(k) = i (M⁻¹ g)ᵀ (corrected) or i gᵀ,
    L(k) = (2d/(λ n0)) Σ_j w(|r_j|) (cos(k·r_j) − 1),

with the Wendland C2 kernel of radius rv, M its moment matrix and C, λ, n0 from the
unstretched lattice (numerics.md, *Variational operators*, *Corrected variational force*,
*Corrected divergence*). The loop is stable where 0 ≤ μ < 2; μ = 1 removes a divergence in
one step. The lattice sum uses the exact offsets; k runs over the Brillouin zone. The free
surface, the walls and the particles' own motion under the force are not in this model.

Used for docs/numerics.md, *Corrected divergence*.
"""

from __future__ import annotations

import argparse

import numpy as np


def wendland(r: np.ndarray, rv: float):
    """W = rv² (1 − q)⁴ (1 + 4q) and ψ = −dW/dr = 20 rv q (1 − q)³, q = r/rv."""
    q = r / rv
    inside = q < 1.0
    w = np.where(inside, rv**2 * (1 - q) ** 4 * (1 + 4 * q), 0.0)
    psi = np.where(inside, 20.0 * rv * q * (1 - q) ** 3, 0.0)
    return w, psi


def largest_gain(sx: float, sy: float, rv: float, re_lap: float, corrected_div: bool, corrected_force: bool, nk: int = 121):
    """max μ(k) over the zone and where it is, with det M of the stretched lattice."""
    m = int(np.ceil(max(rv, re_lap) / min(sx, sy))) + 1
    g = np.arange(-m, m + 1)
    gx, gy = np.meshgrid(g, g, indexing="ij")
    base = np.stack([gx.ravel(), gy.ravel()], axis=1).astype(float)
    base = base[(base**2).sum(axis=1) > 0]
    r0 = np.linalg.norm(base, axis=1)
    _, psi0 = wendland(r0, rv)
    c = (psi0 * r0).sum() / 2.0
    w0 = np.where(r0 < re_lap, re_lap / r0 - 1.0, 0.0)
    n0 = w0.sum()
    lam = (w0 * r0**2).sum() / n0
    off = base * [sx, sy]
    r = np.linalg.norm(off, axis=1)
    rhat = off / r[:, None]
    _, psi = wendland(r, rv)
    moment = np.einsum("k,ka,kb->ab", psi * r, rhat, rhat) / c
    inv = np.linalg.inv(moment)
    w = np.where(r < re_lap, re_lap / r - 1.0, 0.0)
    best = (-np.inf, (0.0, 0.0))
    ks = np.linspace(-np.pi, np.pi, nk)
    for kx in ks / sx:
        for ky in ks / sy:
            kr = off @ [kx, ky]
            lap = 4.0 / (lam * n0) * (w * (1.0 - np.cos(kr))).sum()
            if lap < 1e-12:
                continue
            gk = (np.sin(kr) * psi) @ rhat / c
            force = inv @ gk if corrected_force else gk
            div = inv @ gk if corrected_div else gk
            mu = div @ force / lap
            if mu > best[0]:
                best = (mu, (kx * sx, ky * sy))
    return best[0], best[1], float(np.linalg.det(moment))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rv", type=float, default=3.0, help="kernel radius over l0 (default 3)")
    ap.add_argument("--re-lap", type=float, default=3.1, help="Laplacian radius over l0 (default 3.1)")
    a = ap.parse_args()
    print(f"rv = {a.rv} l0, re_lap = {a.re_lap} l0; largest mu(k) (stable below 2)")
    print("stretch sx / sy | det M | plain D, plain G | plain D, corrected G | corrected D and G")
    for sx in (1.0, 0.9, 0.75, 0.62, 0.55, 0.514):
        cells = []
        for cd, cf in ((False, False), (False, True), (True, True)):
            mu, k, det = largest_gain(sx, 1.0 / sx, a.rv, a.re_lap, cd, cf)
            cells.append(f"{mu:.3f} at k l0 = ({k[0]:.2f}, {k[1]:.2f})")
        print(f"{sx:.3f} / {1 / sx:.3f} | {det:.3f} | " + " | ".join(cells))


if __name__ == "__main__":
    main()
