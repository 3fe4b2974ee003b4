"""Output frames: the VTU writer of mpsflow.output against meshio's, on the same arrays.

    python benchmarks/output_bench.py [--case dam_break_3d] [--l0 0.0047] [--tile 6] [--repeats 3]

Takes the state of `case` at spacing `l0` after 30 steps, repeats its arrays `tile` times
(to reach a frame of about a million particles without stepping one), then writes the frame
with each writer in turn, `repeats` times alternated, and reads each file back: meshio reads
both, `mpsflow.output.read_vtu` ours. Prints wall seconds and bytes per particle.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

import numpy as np


def meshio_write_vtu(path, positions, velocities, pressure, number_density, kinds, free_surface):
    """The frame as meshio writes it (binary: base64 text, zlib at its default level): the
    arrays and cells of mpsflow's frames."""
    import meshio

    from mpsflow.output import _atomic_target, _pad3

    n = positions.shape[0]
    mesh = meshio.Mesh(
        points=_pad3(positions),
        cells=[("vertex", np.arange(n, dtype=np.int64).reshape(-1, 1))],
        point_data={
            "velocity": _pad3(velocities),
            "pressure": np.asarray(pressure, dtype=np.float64),
            "number_density": np.asarray(number_density, dtype=np.float64),
            "kind": np.asarray(kinds, dtype=np.uint8),
            "free_surface": np.asarray(free_surface, dtype=np.uint8),
            "id": np.arange(n, dtype=np.int64),
        },
    )
    with _atomic_target(path) as tmp:
        meshio.write(tmp, mesh, file_format="vtu", binary=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--case", default="dam_break_3d")
    ap.add_argument("--l0", type=float, default=0.0047)
    ap.add_argument("--tile", type=int, default=6)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()

    import meshio

    import mpsflow
    from mpsflow.case import load_case
    from mpsflow.cli import resolve_case_path
    from mpsflow.output import read_vtu, write_vtu

    case = load_case(resolve_case_path(args.case)).replace(**{"numerics.l0": args.l0})
    sim = mpsflow.Simulation(case)
    sim.engine.advance(1e300, 30)
    snap = sim.snapshot()
    keys = ("positions", "velocities", "pressure", "number_density", "kinds", "free_surface")
    arrays = [np.concatenate([snap[k]] * args.tile) for k in keys]
    n = len(arrays[0])
    print(f"{args.case} l0={args.l0:g} x{args.tile}: {n} particles")
    writers = (("meshio", meshio_write_vtu), ("mpsflow", write_vtu))
    with tempfile.TemporaryDirectory() as d:
        for _ in range(args.repeats):
            for name, write in writers:
                path = os.path.join(d, name + ".vtu")
                t = time.perf_counter()
                write(path, *arrays)
                wall = time.perf_counter() - t
                print(f"write {name:8s} {wall:8.4f} s  {os.path.getsize(path) / n:6.1f} B/particle", flush=True)
        for name, _ in writers:
            t = time.perf_counter()
            meshio.read(os.path.join(d, name + ".vtu"))
            print(f"read {name:8s} frame with meshio         {time.perf_counter() - t:8.4f} s")
        t = time.perf_counter()
        read_vtu(os.path.join(d, "mpsflow.vtu"))
        print(f"read mpsflow frame with mpsflow.output.read_vtu {time.perf_counter() - t:8.4f} s")


if __name__ == "__main__":
    main()
