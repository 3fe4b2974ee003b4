"""Log-log plot of time per step against particle count from benchmarks/results.json.

    python benchmarks/plot.py [--out docs/benchmarks_time_per_step.png]   (needs matplotlib)
"""

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

HERE = Path(__file__).resolve().parent


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default=str(HERE.parent / "docs" / "benchmarks_time_per_step.png"))
    args = ap.parse_args()
    data = json.loads((HERE / "results.json").read_text())
    fig, ax = plt.subplots(figsize=(6, 4.5))
    runs = [r for r in data["results"] if "error" not in r]
    for case in sorted({r["case"] for r in runs}):
        for solver in sorted({r["solver"] for r in runs}):
            for threads in (1, 2):
                pts = sorted((r["particles"], 1e3 * r["wall_s"] / r["steps"]) for r in runs
                             if r["case"] == case and r["solver"] == solver and r["threads"] == threads)
                if pts:
                    ax.loglog(*zip(*pts), "o-" if threads == 2 else "s--",
                              label=f"{case.replace('dam_break_', '')}, {solver}, {threads} thread{'s' * (threads > 1)}")
    n = [r["particles"] for r in runs]
    if n:
        lo, hi = min(n), max(n)
        ref = min(1e3 * r["wall_s"] / r["steps"] for r in runs if r["particles"] == lo)
        ax.loglog([lo, hi], [ref, ref * hi / lo], "k:", label="∝ N")
    ax.set_xlabel("particles (all kinds)")
    ax.set_ylabel("wall time per step [ms]")
    ax.set_title("dam break (2D and 3D), steps after 50 from rest")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(args.out)


if __name__ == "__main__":
    main()
