import os
import subprocess
import sys
from pathlib import Path

import pytest

from mpsflow.cli import main, packaged_cases, resolve_case_path

PACKAGED = ["dam_break_2d", "dam_break_3d", "hydrostatic_2d"]


def test_packaged_cases_listed():
    assert set(PACKAGED) <= set(packaged_cases())


@pytest.mark.parametrize("name", PACKAGED)
def test_info_on_packaged_case(name, capsys):
    assert main(["info", name]) == 0
    out = capsys.readouterr().out
    assert "particles: fluid" in out and "wall" in out and "dummy" in out
    assert "n0[n]" in out and "n0[lap]" in out and "lambda" in out
    assert "Courant number" in out
    if name == "dam_break_2d":
        assert "fluid 10658" in out


def test_info_by_path(cases_dir, capsys):
    assert main(["info", str(cases_dir / "hydrostatic_2d.toml")]) == 0
    assert "fluid 1200" in capsys.readouterr().out


def test_bad_case_exits_2_naming_field(tmp_path, capsys):
    p = tmp_path / "bad.toml"
    p.write_text(
        '[case]\nname = "bad"\ndim = 2\n[tank]\nmin = [0, 0]\nmax = [1, 1]\n'
        "[[fluid]]\nmin = [0, 0]\nmax = [0.5, 0.5]\n[numerics]\nl0 = -0.01\n[time]\nend = 1.0\n"
    )
    assert main(["info", str(p)]) == 2
    err = capsys.readouterr().err
    assert "numerics.l0" in err and "-0.01" in err
    assert "Traceback" not in err


def test_run_bad_case_exits_2(tmp_path, capsys):
    p = tmp_path / "bad.toml"
    p.write_text('[case]\nname = "bad"\ndim = 2\n[tank]\nmin = [0, 0]\nmax = [1, 1]\n'
                 "[[fluid]]\nmin = [0, 0]\nmax = [0.5, 0.5]\n[numerix]\nl0 = 0.01\n[time]\nend = 1.0\n")
    assert main(["run", str(p), "--out", str(tmp_path / "out")]) == 2
    assert "did you mean numerics" in capsys.readouterr().err


def test_missing_case_file_exits_2(capsys):
    assert main(["info", "no_such_case_anywhere"]) == 2
    assert "no such case file" in capsys.readouterr().err


def test_python_dash_m(tmp_path):
    src = Path(__file__).resolve().parent.parent / "python"
    env = dict(os.environ)
    env["PYTHONPATH"] = str(src) + os.pathsep + env.get("PYTHONPATH", "")
    r = subprocess.run(
        [sys.executable, "-m", "mpsflow", "info", "hydrostatic_2d"], capture_output=True, text=True, env=env
    )
    assert r.returncode == 0, r.stderr
    assert "fluid 1200" in r.stdout


def test_resolve_case_path(cases_dir):
    # The packaged case (wherever the package is installed) is the repository's case file.
    packaged = resolve_case_path("dam_break_2d")
    assert packaged.read_text() == (cases_dir / "dam_break_2d.toml").read_text()
    assert resolve_case_path("dam_break_2d.toml").name == "dam_break_2d.toml"


def test_sigterm_checkpoints_and_resume_finishes(tmp_path, cases_dir):
    """SIGTERM in the middle of `mpsflow run`: the run finishes its steps under way, writes a
    checkpoint, flushes, exits 143 naming the checkpoint; every file it leaves opens; `mpsflow
    resume` then finishes, and its last frame equals an uninterrupted run's bit for bit."""
    pytest.importorskip("mpsflow._core")
    import signal
    import subprocess
    import sys
    import time

    import meshio

    case = tmp_path / "db.toml"
    text = (cases_dir / "dam_break_2d.toml").read_text()
    text = text.replace("l0 = 0.002          # a/73", "l0 = 0.0073")
    text = text.replace("end = 1.0", "end = 0.6").replace("output_interval = 0.02", "output_interval = 0.05")
    case.write_text(text)
    run = [sys.executable, "-m", "mpsflow", "run", str(case), "--no-progress", "--out"]
    proc = subprocess.Popen(run + [str(tmp_path / "b")], stderr=subprocess.PIPE, text=True)
    frames = tmp_path / "b" / "frames"
    deadline = time.monotonic() + 120
    while len(list(frames.glob("*.vtu"))) < 3 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)  # until t ≥ 0.1 s of the 0.6 s run
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    assert "interrupted by SIGTERM" in err and "ckpt_" in err and "mpsflow resume" in err
    assert list((tmp_path / "b" / "checkpoints").glob("ckpt_*.npz"))
    for vtu in (tmp_path / "b" / "frames").glob("*.vtu"):
        meshio.read(vtu)
    assert not list((tmp_path / "b").rglob(".tmp-*"))
    done = subprocess.run([sys.executable, "-m", "mpsflow", "resume", str(tmp_path / "b"), "--no-progress"],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    subprocess.run(run + [str(tmp_path / "a")], check=True, capture_output=True, timeout=300)
    last = sorted((tmp_path / "a" / "frames").glob("*.vtu"))[-1].name
    ma, mb = meshio.read(tmp_path / "a" / "frames" / last), meshio.read(tmp_path / "b" / "frames" / last)
    assert ma.points.tobytes() == mb.points.tobytes()
    assert ma.point_data["pressure"].tobytes() == mb.point_data["pressure"].tobytes()


def test_blow_up_stops_with_named_particles_and_diagnostic_frames(tmp_path):
    """A speed bound below the flow's speed: the run stops with the step, time, cause and
    particle ids, exit 1, and writes the last good and the failing state as VTU (issue 6)."""
    pytest.importorskip("mpsflow._core")
    import subprocess
    import sys

    import meshio

    case = tmp_path / "c.toml"
    case.write_text(
        '[case]\nname = "c"\ndim = 2\n[tank]\nmin = [0.0, 0.0]\nmax = [0.4, 0.3]\n'
        '[[fluid]]\nmin = [0.0, 0.0]\nmax = [0.1, 0.2]\n[numerics]\nl0 = 0.01\nmax_speed = 0.5\n'
        '[time]\nend = 0.5\n'
    )
    done = subprocess.run([sys.executable, "-m", "mpsflow", "run", str(case), "--no-progress", "--out",
                           str(tmp_path / "r")], capture_output=True, text=True, timeout=300)
    assert done.returncode == 1
    err = " ".join(done.stderr.split())
    assert "faster than the bound 0.5000 m/s" in err and "step " in err and "t = " in err
    for name in ("last_good", "failed"):
        m = meshio.read(tmp_path / "r" / "diagnostics" / f"{name}.vtu")
        assert len(m.points) > 0
    assert "diagnostic frames" in (tmp_path / "r" / "run.log").read_text()
