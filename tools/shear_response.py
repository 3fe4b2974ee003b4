"""Does the discrete water flow under slow shear, or spring back like a solid?

    python tools/shear_response.py vortex [--l0 L0] [--gravity G] [--set KEY=VALUE ...]
    python tools/shear_response.py wave   [--l0 L0] [--set KEY=VALUE ...]

`vortex`: the steady Euler vortex in a 0.4 m square pool (mpsflow.flowchecks.box_vortex);
prints L(t)/L(0) of its angular momentum every 0.05 s (1 for a fluid). `wave`: the first
sloshing mode of a 1 m x 0.5 m tank started from the flat surface with linear theory's velocity
(mpsflow.flowchecks.standing_wave); prints the measured against the theoretical period and the
extrema of the centre-of-mass swing. `--set` takes `[numerics]` keys with JSON values, e.g.
`--set operators='"ko96"'`. Used for docs/numerics.md, *Shear response*.
"""

from __future__ import annotations

import argparse
import json

from mpsflow.flowchecks import box_vortex, standing_wave


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("check", choices=("vortex", "wave"))
    ap.add_argument("--l0", type=float, default=0.02)
    ap.add_argument("--gravity", type=float, default=9.81, help="vortex only")
    ap.add_argument("--time", type=float, default=None, help="vortex: run time [s]; wave: periods")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    a = ap.parse_args(argv)
    numerics = {}
    for kv in a.set:
        k, _, v = kv.partition("=")
        try:
            numerics[k] = json.loads(v)
        except json.JSONDecodeError:
            numerics[k] = v
    if a.check == "vortex":
        r = box_vortex(l0=a.l0, gravity=a.gravity, t_end=a.time or 0.5, numerics=numerics)
        print(f"box vortex, l0 = {a.l0} m, g = {a.gravity} m/s^2, {numerics or 'defaults'}: {r['steps']} steps")
        print("  t [s]      " + " ".join(f"{t:6.2f}" for t in r["t"]))
        print("  L(t)/L(0)  " + " ".join(f"{x:+6.2f}" for x in r["ratio"]))
    else:
        r = standing_wave(l0=a.l0, periods=a.time or 2.5, numerics=numerics)
        err = r["period_measured"] / r["period"] - 1.0
        print(f"standing wave, l0 = {a.l0} m, {numerics or 'defaults'}: {r['steps']} steps")
        print(f"  period {r['period_measured']:.3f} s against {r['period']:.3f} s (linear theory): {100 * err:+.1f} %")
        print(f"  x_cm amplitude, theory {1000 * r['x_cm_amplitude']:.2f} mm; extrema (t s, mm): "
              + ", ".join(f"({t:.2f}, {1000 * x:+.2f})" for t, x in r["extrema"]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
