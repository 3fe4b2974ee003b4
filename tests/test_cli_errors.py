"""One `error:` line with the documented exit status where a traceback used to be (issue 26,
item 6): a case file that is not UTF-8 or is binary (2), a run folder that cannot be written
(2), a full disk or `ulimit -f` in the middle of a run (1), SIGINT while the command starts
(130). Each failure keeps every frame and checkpoint written before it."""

import errno
import os
import resource
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from mpsflow.cli import main

from conftest import tiny_2d_case



def _one_error_line(err: str) -> str:
    assert "Traceback" not in err, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    return lines[0]


def _listed(run_dir: Path):
    return [ds.get("file") for ds in ET.parse(run_dir / "run.pvd").getroot().iter("DataSet")]


@pytest.mark.parametrize(
    "data, cause",
    [
        (b'[case]\nname = "caf\xe9"\n', "not UTF-8 text (byte 0xe9 at offset 18, line 2)"),
        (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR", "a binary file (a NUL byte at offset 8)"),
        (b"\xff\xfe[\x00c\x00a\x00s\x00e\x00]\x00", "a binary file"),  # UTF-16
    ],
)
@pytest.mark.parametrize("command", ["info", "run"])
def test_a_case_file_that_is_not_utf8_text_is_one_line(tmp_path, capsys, data, cause, command):
    path = tmp_path / "case.toml"
    path.write_bytes(data)
    args = [command, str(path)] + (["--out", str(tmp_path / "out")] if command == "run" else [])
    assert main(args) == 2
    line = _one_error_line(capsys.readouterr().err)
    assert str(path) in line and cause in line, line
    assert not (tmp_path / "out").exists()


def _refuse_writes_under(monkeypatch, folder: Path, code=errno.EROFS):
    """Every open for writing, mkdir and mkstemp under ``folder`` fails with ``code``, as on a
    read-only file system (tests run as root in CI, where chmod does not stop a write)."""
    real_open, real_mkdir = os.open, os.mkdir
    folder = str(folder)

    def refuse(path):
        return str(path) == folder or str(path).startswith(folder + os.sep)

    def fake_open(path, flags, *a, **k):
        if refuse(path) and flags & (os.O_WRONLY | os.O_RDWR | os.O_CREAT):
            raise OSError(code, os.strerror(code), str(path))
        return real_open(path, flags, *a, **k)

    def fake_mkdir(path, *a, **k):
        if refuse(path):
            raise OSError(code, os.strerror(code), str(path))
        return real_mkdir(path, *a, **k)

    monkeypatch.setattr(os, "open", fake_open)
    monkeypatch.setattr(os, "mkdir", fake_mkdir)


def test_a_read_only_run_folder_is_one_line_and_keeps_its_files(tmp_path, capsys, monkeypatch):
    pytest.importorskip("mpsflow._core")
    case = tmp_path / "c.toml"
    case.write_text(tiny_2d_case(end=0.04, checkpoint_every=0.04))
    out = tmp_path / "ro"
    assert main(["run", str(case), "--no-progress", "--out", str(out)]) == 0
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    capsys.readouterr()
    with monkeypatch.context() as m:
        _refuse_writes_under(m, out)
        assert main(["run", str(case), "--no-progress", "--out", str(out), "--overwrite"]) == 2
        line = _one_error_line(capsys.readouterr().err)
        assert str(out) in line and "cannot write there (Read-only file system)" in line, line
        fresh = out / "new"  # a folder that cannot be created
        assert main(["run", str(case), "--no-progress", "--out", str(fresh)]) == 2
        line = _one_error_line(capsys.readouterr().err)
        assert str(fresh) in line and "cannot create the run folder" in line, line
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="root writes into a read-only folder")
def test_a_chmod_read_only_run_folder_is_one_line(tmp_path, capsys):
    case = tmp_path / "c.toml"
    case.write_text(tiny_2d_case(end=0.04, checkpoint_every=0.04))
    out = tmp_path / "ro"
    out.mkdir()
    out.chmod(0o555)
    try:
        assert main(["run", str(case), "--no-progress", "--out", str(out)]) == 2
    finally:
        out.chmod(0o755)
    assert "Permission denied" in _one_error_line(capsys.readouterr().err)


def test_ulimit_f_stops_the_run_with_one_line_and_keeps_the_frames(tmp_path):
    """`ulimit -f` of 50 kB: the frames (7 kB) are written, the first checkpoint (75 kB) is
    not; the run stops at once, exit 1, naming the checkpoint and the cause; the frames before
    are whole and listed, no temporary file is left, and run.json says failed."""
    pytest.importorskip("mpsflow._core")
    import json

    import meshio

    case = tmp_path / "c.toml"
    case.write_text(tiny_2d_case(end=0.2, checkpoint_every=0.04))
    out = tmp_path / "run"

    def limit_file_size():
        resource.setrlimit(resource.RLIMIT_FSIZE, (50_000, 50_000))

    done = subprocess.run([sys.executable, "-m", "mpsflow", "run", str(case), "--no-progress", "--out", str(out)],
                          capture_output=True, text=True, timeout=120, preexec_fn=limit_file_size)
    assert done.returncode == 1, done.stderr
    line = _one_error_line("\n".join(ln for ln in done.stderr.splitlines() if not ln.startswith("mpsflow: ")))
    assert "cannot write " + str(out / "checkpoints" / "ckpt_") in line and "File too large" in line, line
    assert "ulimit -f" in line and "are intact" in line
    listed = _listed(out)
    assert len(listed) >= 3
    for rel in listed:
        assert len(meshio.read(out / rel).points) > 0
    assert not list(out.rglob(".tmp-*"))
    info = json.loads((out / "run.json").read_text())
    assert info["status"] == "failed" and "File too large" in info["error"]


def test_a_full_disk_mid_run_is_one_line_and_keeps_the_frames_before(tmp_path, capsys, monkeypatch):
    pytest.importorskip("mpsflow._core")
    import mpsflow.output as output

    case = tmp_path / "c.toml"
    case.write_text(tiny_2d_case(end=0.1, checkpoint_every=0.04))
    reference = tmp_path / "reference"
    assert main(["run", str(case), "--no-progress", "--out", str(reference)]) == 0
    capsys.readouterr()
    real = output.write_vtu

    def full_at_frame_3(path, *a, **k):
        if Path(path).name == "frame_000003.vtu":
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        return real(path, *a, **k)

    monkeypatch.setattr(output, "write_vtu", full_at_frame_3)
    out = tmp_path / "run"
    assert main(["run", str(case), "--no-progress", "--out", str(out)]) == 1
    line = _one_error_line("\n".join(ln for ln in capsys.readouterr().err.splitlines() if not ln.startswith("mpsflow: ")))
    assert f"cannot write {out / 'frames' / 'frame_000003.vtu'}" in line and "the disk is full" in line, line
    assert _listed(out) == [f"frames/frame_{k:06d}.vtu" for k in range(3)]
    for k in range(3):
        name = f"frame_{k:06d}.vtu"
        assert (out / "frames" / name).read_bytes() == (reference / "frames" / name).read_bytes()
    for ckpt in (out / "checkpoints").glob("ckpt_*.npz"):
        from mpsflow.simulation import read_checkpoint

        read_checkpoint(ckpt)


def test_sigint_while_run_starts_is_one_line(tmp_path):
    """The case file is a FIFO that the test holds open without writing: `mpsflow run` is
    blocked reading it, after its imports and before any output, when SIGINT comes."""
    fifo = tmp_path / "case.toml"
    os.mkfifo(fifo)
    out = tmp_path / "run"
    # SIGINT at its default in the run, as at a terminal: a test suite started in the
    # background by a shell without job control inherits SIGINT ignored, and Python keeps an
    # inherited SIG_IGN instead of installing its KeyboardInterrupt handler
    proc = subprocess.Popen([sys.executable, "-m", "mpsflow", "run", str(fifo), "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 60
    writer = None
    while writer is None and time.monotonic() < deadline:
        try:
            writer = os.open(fifo, os.O_WRONLY | os.O_NONBLOCK)  # succeeds once the run reads it
        except OSError:
            time.sleep(0.01)
    assert writer is not None and proc.poll() is None
    try:
        time.sleep(0.1)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        os.close(writer)
    assert proc.returncode == 130, err
    line = _one_error_line(err)
    assert "interrupted by SIGINT while run was starting; nothing was written" in line
    assert not out.exists()


def test_sigint_while_building_the_particles_is_one_line(tmp_path, capsys, monkeypatch):
    pytest.importorskip("mpsflow._core")
    import mpsflow.simulation as simulation

    def interrupted(case):
        raise KeyboardInterrupt

    monkeypatch.setattr(simulation, "generate", interrupted)
    case = tmp_path / "c.toml"
    case.write_text(tiny_2d_case(end=0.04, checkpoint_every=0.04))
    assert main(["run", str(case), "--out", str(tmp_path / "run")]) == 130
    assert "while run was starting" in _one_error_line(capsys.readouterr().err)
    assert not (tmp_path / "run").exists()
