"""The speed harness runs (issue 5: in CI in quick form, so that it cannot rot). Not timed:
only that it completes and reports every field with a sane value."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def test_harness_quick_form_reports_every_field(tmp_path):
    pytest.importorskip("mpsflow._core")
    out = tmp_path / "results.json"
    proc = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "run.py"), "--quick", "--divisions", "20",
         "--steps", "3", "--threads", "1", "--ceiling", "--out", str(out)],
        capture_output=True, text=True, timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    data = json.loads(out.read_text())
    # the figures name the commit they were measured at (None outside a git checkout)
    commit = data["meta"]["commit"]
    assert commit is None or len(commit.split("+")[0]) >= 7, commit
    res = data["results"]
    assert len(res) == 2 and not any("error" in r for r in res), res
    r, pair = res
    assert r["threads"] == 1 and pair["threads"] == "1+1"
    assert r["steps"] == 3 and r["particles"] > r["fluid"] > 0
    for key in ("wall_s", "particle_steps_per_s", "fluid_sim_seconds_per_wall_second", "ppe_iterations_mean",
                "peak_rss_bytes", "bytes_per_particle", "engine_heap_bytes", "engine_bytes_per_particle"):
        assert r[key] > 0, key
    # the engine's buffers are part of the process: their sum cannot exceed its peak
    assert r["engine_heap_bytes"] == sum(r["engine_heap_by_part"].values()) < r["peak_rss_bytes"]
    assert {"neighbour lists", "ppe matrix", "particles"} <= set(r["engine_heap_by_part"])
    assert set(r["phase_s"]) >= {"neighbour_search", "solve", "solver_setup", "correction", "output"}
    # the output phase: a short run's frames (its first and last), their cost per frame times
    # the frames the case's output interval puts in the timed window
    assert r["output_s_per_frame"] > 0 and r["output_vtu_bytes_per_frame"] > r["particles"]
    window = r["output_frames_in_window"]
    assert window > 0 and r["phase_s"]["output"] == pytest.approx(r["output_s_per_frame"] * window)
    assert r["peak_rss_with_output_bytes"] >= r["peak_rss_bytes"]
    assert "B/particle" in proc.stdout
    # every advance call builds its lists afresh once; at the default Courant number 0.2 a
    # particle moves at most 0.2 l0 a step, within the 0.25 l0 a list allows, so no step
    # needs a second build
    assert 0.0 < r["list_builds_per_step"] <= 1.0, r["list_builds_per_step"]
    # the steal share is a fraction of the machine's CPU time (None off Linux)
    steal = r["cpu_steal_share"]
    assert steal is None or 0.0 <= steal <= 1.0, steal
    assert steal is None or "steal" in proc.stdout
    # --ceiling: two 1-thread copies at once, their rates summed over the rate of one alone
    copies = pair["copies_particle_steps_per_s"]
    assert len(copies) == 2 and min(copies) > 0, copies
    # against the mean of the copy alone before (the 1-thread entry) and right after the pair
    alone = pair["alone_particle_steps_per_s"]
    assert len(alone) == 2 and alone[0] == r["particle_steps_per_s"] and alone[1] > 0, alone
    assert pair["ceiling_ratio"] == pytest.approx(sum(copies) / (sum(alone) / 2))
    assert "two 1-thread copies at once" in proc.stdout and "ceiling of 2 threads / 1" in proc.stdout
