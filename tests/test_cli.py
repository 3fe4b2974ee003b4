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
