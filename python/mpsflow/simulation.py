"""The :class:`Simulation`: a case, its particles and the engine ``mpsflow._core.Engine``."""

from __future__ import annotations

import contextlib
import math
import sys
import time as _time
from pathlib import Path
from typing import Any, Callable, Dict, Optional, Union

import numpy as np

from .case import Case, load_case
from .geometry import Particles, check_memory, generate

if False:  # typing only
    from .output import RunWriter  # noqa: F401

__all__ = ["Simulation", "EngineUnavailable"]

# t_end for "just take n steps": finite (the engine ignores an infinite t_end), far beyond any run
_FAR_FUTURE = 1.0e300


#: Version of the checkpoint file layout written by :meth:`Simulation.save_checkpoint`.
CHECKPOINT_FORMAT = 1


class RunInterrupted(Exception):
    """A run stopped by SIGINT or SIGTERM after finishing its current steps; the state was
    checkpointed to ``checkpoint`` and every output flushed."""

    def __init__(self, signum: int, time: float, checkpoint: Optional[Path]) -> None:
        import signal

        self.signum = signum
        self.signal_name = signal.Signals(signum).name
        self.time = time
        self.checkpoint = checkpoint
        where = f"; checkpoint {checkpoint}" if checkpoint else ""
        super().__init__(f"interrupted by {self.signal_name} at t = {time:.6g} s{where}")


class EngineUnavailable(ImportError):
    """The compiled extension ``mpsflow._core`` is not built or cannot be imported."""


def _engine_class():
    try:
        from . import _core  # noqa: PLC0415 - imported lazily on purpose
    except ImportError as e:
        raise EngineUnavailable(
            "the compiled engine mpsflow._core is not available (build it with `maturin develop`): " + str(e)
        ) from e
    return _core.Engine


class Simulation:
    """A running MPS simulation of a :class:`~mpsflow.case.Case`."""

    def __init__(self, case: Case, particles: Optional[Particles] = None) -> None:
        self.case = case
        if particles is None:
            check_memory(case)
        self.particles = particles if particles is not None else generate(case)
        Engine = _engine_class()
        p = self.particles
        self.engine = Engine(
            case.dim, p.positions, p.velocities, p.kinds, p.normals, case.engine_params(), p.group.astype(np.int64)
        )
        self._last_iterations: Optional[int] = None
        self._last_residual: Optional[float] = None

    @classmethod
    def from_case(cls, src: Union[str, Path, Dict[str, Any], Case]) -> "Simulation":
        """Build from a case file path, a case dict or a :class:`Case`."""
        return cls(load_case(src))

    # ------------------------------------------------------------------ checkpoints
    def save_checkpoint(self, path: Union[str, Path], writer_state: Optional[Dict[str, Any]] = None) -> Path:
        """Write the full state (particles in the engine's order, pressure, clock, case,
        version) to ``path`` (.npz) atomically: temporary file, fsync, rename."""
        import io
        import json

        from . import __version__
        from .output import atomic_write_bytes

        state = {k: np.asarray(v) for k, v in self.engine.state().items()}
        buf = io.BytesIO()
        np.savez(
            buf,
            **state,
            case=np.array(json.dumps(self.case.raw)),
            version=np.array(__version__),
            format=np.array(CHECKPOINT_FORMAT),
            dim=np.array(self.case.dim),
            writer=np.array(json.dumps(writer_state)),
        )
        path = Path(path)
        atomic_write_bytes(path, buf.getvalue())
        return path

    @classmethod
    def from_checkpoint(cls, path: Union[str, Path]) -> "Simulation":
        """Continue from :meth:`save_checkpoint`: the same steps as the uninterrupted run give
        bit-for-bit the same particles."""
        import json

        with np.load(Path(path), allow_pickle=False) as z:
            if int(z["format"]) != CHECKPOINT_FORMAT:
                raise ValueError(f"{path}: checkpoint format {int(z['format'])}, this mpsflow reads {CHECKPOINT_FORMAT}")
            case = load_case(json.loads(str(z["case"])))
            state = {k: z[k] for k in ("positions", "velocities", "normals", "kinds", "pressure", "ids")}
            # moving walls: groups and the initial geometry they are placed from
            state.update({k: z[k] for k in ("groups", "reference_positions", "reference_normals") if k in z.files})
            state.update(time=float(z["time"]), step_count=int(z["step_count"]), removed=int(z["removed"]))
        sim = cls.__new__(cls)
        sim.case = case
        sim.particles = generate(case)
        sim.engine = _engine_class().from_state(case.dim, state, case.engine_params())
        sim._last_iterations = None
        sim._last_residual = None
        return sim

    def _write_diagnostics(self, writer: "RunWriter", last_good) -> str:
        """The last good state (start of the failed chunk of steps) and the failing one, as
        VTU files in ``diagnostics/``; returns their paths for the error message."""
        from .output import write_vtu

        folder = writer.out / "diagnostics"
        paths = []
        for name, snap in (("last_good", last_good[1]), ("failed", self.snapshot())):
            path = folder / f"{name}.vtu"
            write_vtu(path, snap["positions"], snap["velocities"], snap["pressure"],
                      snap["number_density"], snap["kinds"], snap["free_surface"])
            paths.append(str(path))
        writer.note(f"diagnostic frames: last good state at t = {last_good[0]:.6f} s, failing state")
        return ", ".join(paths)

    @classmethod
    def resume(cls, run_dir: Union[str, Path], progress: bool = True) -> Dict[str, Any]:
        """Continue the run in ``run_dir`` from its newest checkpoint to the case's end; the
        frames, probes and log already written are kept, none duplicated."""
        import json

        from .output import RunWriter

        run_dir = Path(run_dir)
        found = sorted((run_dir / "checkpoints").glob("ckpt_*.npz"))
        if not found:
            raise FileNotFoundError(f"{run_dir}: no checkpoint in {run_dir / 'checkpoints'}")
        sim = cls.from_checkpoint(found[-1])
        with np.load(found[-1], allow_pickle=False) as z:
            state = json.loads(str(z["writer"]))
        if state is None:
            raise ValueError(f"{found[-1]}: this checkpoint holds no run outputs to continue")
        writer = RunWriter.reopen(run_dir, sim.case, state)
        writer.note(f"resumed from {found[-1].name} at t = {sim.time:.6f} s, step {sim.step_count}")
        return sim.run(progress=progress, writer=writer)

    # ------------------------------------------------------------------ state
    @property
    def positions(self) -> np.ndarray:
        return self.engine.positions()

    @property
    def velocities(self) -> np.ndarray:
        return self.engine.velocities()

    @property
    def pressure(self) -> np.ndarray:
        return self.engine.pressure()

    @property
    def number_density(self) -> np.ndarray:
        return self.engine.number_density()

    @property
    def kinds(self) -> np.ndarray:
        return self.engine.kinds()

    @property
    def free_surface(self) -> np.ndarray:
        return self.engine.free_surface()

    @property
    def time(self) -> float:
        return float(self.engine.time)

    @property
    def step_count(self) -> int:
        return int(self.engine.step_count)

    @property
    def dt(self) -> float:
        return float(self.engine.dt)

    @property
    def n0(self) -> Dict[str, float]:
        return dict(self.engine.n0())

    def set_fluid_velocities(self, velocities: np.ndarray) -> None:
        """Replace the fluid particles' velocities: ``velocities`` is (n, dim) in input order,
        as :attr:`velocities` returns it; the rows of wall and dummy particles are ignored (they
        keep their motion). The values are not checked, so that a fault can be planted on
        purpose: the next step's state check stops the run on a non-finite or too fast value or
        a particle outside the domain, naming the particles."""
        self.engine.set_fluid_velocities(np.ascontiguousarray(velocities, dtype=np.float64))

    def snapshot(self) -> Dict[str, np.ndarray]:
        return {
            "positions": self.positions,
            "velocities": self.velocities,
            "pressure": self.pressure,
            "number_density": self.number_density,
            "kinds": self.kinds,
            "free_surface": self.free_surface,
        }

    def probes(self) -> Dict[str, Dict[str, float]]:
        """Current values of the case's probes: {"pressure": {name: Pa}, "water_level": {name: m},
        "force": {column: N (2D: N/m) or N·m}}."""
        from .probes import force_columns, sample_forces, sample_pressure, sample_water_level

        pos, kinds = self.positions, self.kinds
        pr = sample_pressure(self.case, pos, self.pressure, kinds, self.particles)
        wl = sample_water_level(self.case, pos, kinds, self.particles)
        return {
            "pressure": {p.name: v for p, v in zip(self.case.pressure_probes, pr)},
            "water_level": {p.name: v for p, v in zip(self.case.water_level_probes, wl)},
            "force": dict(zip(force_columns(self.case), sample_forces(self.case, self.particles, self.pressure, pos))),
        }

    # ------------------------------------------------------------------ stepping
    def _advance(self, t_end: float, max_steps: int) -> np.ndarray:
        rows = np.asarray(self.engine.advance(float(t_end), int(max_steps)), dtype=np.float64).reshape(-1, 5)
        if rows.shape[0]:
            self._last_iterations = int(rows[-1, 3])
            self._last_residual = float(rows[-1, 4])
        return rows

    def step(self, n: int = 1) -> np.ndarray:
        """Take ``n`` time steps; returns the rows (step, time, dt, iterations, residual)."""
        if n < 1:
            raise ValueError("n must be >= 1")
        return self._advance(_FAR_FUTURE, n)

    def run(
        self,
        until: Optional[float] = None,
        out_dir: Optional[Union[str, Path]] = None,
        progress: bool = True,
        overwrite: bool = False,
        chunk: int = 20,
        writer: Optional["RunWriter"] = None,
        on_frame: Optional[Callable[["Simulation"], None]] = None,
        before_chunk: Optional[Callable[["Simulation"], None]] = None,
    ) -> Dict[str, Any]:
        """Advance to ``until`` (default: the case's end time).

        With ``out_dir``, a frame is written at t = 0 and at every output interval (and at the
        end), probes are sampled after every chunk of steps, and run.log / run.json / CSVs are
        rewritten at every frame. Every ``time.checkpoint_every`` of simulated time (at a
        frame), and after every ``time.checkpoint_wall_minutes`` of wall-clock time since the
        last checkpoint (at the end of the chunk of steps under way), the state goes to
        ``checkpoints/`` (the last two kept). ``writer`` continues the
        outputs of an earlier run (see :meth:`resume`). ``on_frame(sim)`` is called after each frame
        is written (e.g. to sample the process's memory, benchmarks/soak.py).
        ``before_chunk(sim)`` is called before every chunk of at most ``chunk`` steps, after the
        outputs and checkpoint of the chunk before; it may change the state (e.g.
        :meth:`set_fluid_velocities`, to plant a fault mid-run and see how the run stops), and
        the chunk, its failure diagnostics (``last_good`` is the state the chunk starts from)
        and the later outputs all see the change. Returns the run summary (run.json).
        """
        from .output import RunWriter
        from .probes import sample_pressure, sample_water_level

        case = self.case
        until = float(case.end if until is None else until)
        interval = case.output_interval
        t_start = self.time
        eps = 1e-12 * max(1.0, abs(until))
        resuming = writer is not None
        if writer is None and out_dir is not None:
            writer = RunWriter(out_dir, case, overwrite=overwrite)
        if writer is not None:  # force probes read the wall pressures at each probe sample
            writer.watch_forces(self)
        every = case.checkpoint_every
        next_checkpoint = (math.floor(t_start / every + 1e-9) + 1) * every if every > 0 else math.inf
        wall_every = 60.0 * case.checkpoint_wall_minutes
        last_checkpoint_wall = _time.monotonic()
        reporter = _make_reporter(progress, t_start, until)
        wall0 = _time.perf_counter()
        steps0 = self.step_count
        status = "running"
        error: Optional[str] = None
        # wall seconds of this run's output phase: frames, probe samples, checkpoints, and the
        # run files rewritten with them (the engine times its own phases, from its start)
        output_s = 0.0
        engine_phases0 = dict(self.engine.phase_times())

        @contextlib.contextmanager
        def timed_output():  # a `with` block, or a decorator of the output's functions
            nonlocal output_s
            t = _time.perf_counter()
            try:
                yield
            finally:
                output_s += _time.perf_counter() - t

        def summary() -> Dict[str, Any]:
            from . import __version__

            return {
                "mpsflow_version": __version__,
                "status": status,
                "error": error,
                "case": case.to_dict(),
                "case_file": str(case.source) if case.source is not None else None,
                "particles": self.particles.counts(),
                "n0": self.n0,
                "engine_params": case.engine_params(),
                "steps": self.step_count,
                "simulated_time": self.time,
                "removed_particles": int(self.engine.removed),
                "wall_time_s": _time.perf_counter() - wall0,
                "frames": len(writer.frames) if writer else 0,
                "ppe_iterations": writer.ppe_stats() if writer else None,
                # this run's seconds by phase, as wall_time_s is this run's
                "phase_times": {
                    **{k: v - engine_phases0.get(k, 0.0) for k, v in dict(self.engine.phase_times()).items()},
                    "output": output_s,
                },
            }

        @timed_output()
        def sample() -> None:
            pos, kinds = self.positions, self.kinds
            writer.add_probes(
                self.time,
                sample_pressure(case, pos, self.pressure, kinds, self.particles),
                sample_water_level(case, pos, kinds, self.particles),
            )

        @timed_output()
        def frame() -> None:
            snap = self.snapshot()
            writer.write_frame(self.time, snap)
            writer.add_probes(
                self.time,
                sample_pressure(case, snap["positions"], snap["pressure"], snap["kinds"], self.particles),
                sample_water_level(case, snap["positions"], snap["kinds"], self.particles),
            )
            writer.flush()
            writer.write_json(summary())
            reporter.frame(len(writer.frames) - 1, self.time)
            if on_frame is not None:
                on_frame(self)

        @timed_output()
        def checkpoint(force: bool = False, at_frame: bool = True) -> Optional[Path]:
            """Checkpoint when forced, at the first frame at or after the next multiple of
            ``checkpoint_every``, or when ``checkpoint_wall_minutes`` have passed. Called only
            between chunks of steps: a run resumed there cuts its chunks where the
            uninterrupted run did, so probes are sampled at the same steps."""
            nonlocal next_checkpoint, last_checkpoint_wall
            if writer is None:
                return None
            by_wall = wall_every > 0 and _time.monotonic() - last_checkpoint_wall >= wall_every
            by_time = at_frame and self.time >= next_checkpoint - eps
            if not (force or by_time or by_wall):
                return None
            folder = writer.out / "checkpoints"
            path = self.save_checkpoint(folder / f"ckpt_{self.step_count:09d}.npz", writer_state=writer.state())
            for old in sorted(folder.glob("ckpt_*.npz"))[:-2]:
                old.unlink()
            if every > 0:
                next_checkpoint = (math.floor(self.time / every + 1e-9) + 1) * every
            last_checkpoint_wall = _time.monotonic()
            return path

        # SIGINT / SIGTERM: finish the steps under way, checkpoint, flush, then stop.
        import signal
        import threading

        caught: list = []
        previous = {}
        if writer is not None and threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                previous[sig] = signal.signal(sig, lambda signum, _frame: caught.append(signum))

        if writer is not None and not resuming:
            counts = self.particles.counts()
            writer.header(
                [
                    f"mpsflow {summary()['mpsflow_version']} case {case.name} (dim {case.dim})",
                    "particles " + " ".join(f"{k}={v}" for k, v in counts.items()),
                    "n0 " + " ".join(f"{k}={v:.6g}" for k, v in self.n0.items()),
                    f"l0={case.l0:g} m dt_mode={case.dt_mode} dt={case.dt:.6g} s courant={case.courant:g}"
                    f" u_est={case.u_est:.4g} m/s",
                    "columns: step time[s] dt[s] ppe_iterations ppe_relative_residual",
                ]
            )
            frame()
        reporter.start()
        try:
            k_next = int(math.floor(t_start / interval + 1e-9)) + 1
            while self.time < until - eps:
                if before_chunk is not None:
                    before_chunk(self)
                target = min(k_next * interval, until)
                t_before, s_before = self.time, self.step_count
                removed_before = int(self.engine.removed)
                # the state the chunk starts from, for the diagnostic frames of a failure
                last_good = None
                if writer is not None:
                    with timed_output():
                        last_good = (self.time, self.snapshot())
                try:
                    rows = self._advance(target, chunk)
                except RuntimeError as e:
                    if writer is None:
                        raise
                    raise RuntimeError(f"{e}; diagnostic frames: {self._write_diagnostics(writer, last_good)}") from e
                if writer is not None:
                    with timed_output():
                        writer.add_steps(rows)
                    removed = int(self.engine.removed) - removed_before
                    if removed:
                        writer.note(
                            f"t = {self.time:.6f} s: removed {removed} fluid particle(s) that left "
                            f"the domain (total {int(self.engine.removed)})"
                        )
                if rows.shape[0] == 0 and self.time <= t_before and self.step_count == s_before:
                    raise RuntimeError(f"engine made no progress at t = {self.time:.6g} s")
                reporter.update(self.time, self.step_count - steps0, self._last_iterations, self.dt)
                if self.time >= target - eps:
                    if writer is not None:
                        frame()
                        checkpoint()
                    k_next = int(math.floor(self.time / interval + 1e-9)) + 1
                elif writer is not None:
                    sample()
                    if wall_every > 0 and not caught:
                        checkpoint(at_frame=False)
                if caught:
                    writer.flush()
                    path = checkpoint(force=True)
                    writer.note(f"stopped by {signal.Signals(caught[0]).name}; checkpoint {path.name}")
                    raise RunInterrupted(caught[0], self.time, path)
            status = "completed"
        except RunInterrupted as e:
            status, error = "interrupted", str(e)
            raise
        except KeyboardInterrupt:
            status, error = "interrupted", "interrupted by the user"
            raise
        except Exception as e:
            status, error = "failed", str(e)
            raise
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)
            reporter.stop()
            if writer is not None:
                if not writer.frames or abs(writer.frames[-1][0] - self.time) > eps:
                    if status != "completed":
                        with contextlib.suppress(Exception):
                            frame()
                with timed_output():
                    writer.flush()
                    writer.write_json(summary())
        result = summary()
        return result


# --------------------------------------------------------------------------- progress
def _make_reporter(progress: bool, t0: float, until: float):
    if progress and sys.stderr.isatty():
        return _RichReporter(t0, until)
    return _PlainReporter(t0, until)


class _PlainReporter:
    """Plain log lines, at most one every ``every`` wall seconds (and one per frame)."""

    def __init__(self, t0: float, until: float, every: float = 5.0) -> None:
        self.t0, self.until, self.every = t0, until, every
        self.wall0 = _time.perf_counter()
        self.last = -math.inf
        self.steps = 0

    def start(self) -> None:
        self.wall0 = _time.perf_counter()

    def update(self, t: float, steps: int, iterations: Optional[int], dt: float) -> None:
        self.steps = steps
        now = _time.perf_counter()
        if now - self.last < self.every:
            return
        self.last = now
        el = now - self.wall0
        rate = steps / el if el > 0 else 0.0
        frac = (t - self.t0) / (self.until - self.t0) if self.until > self.t0 else 1.0
        eta = el * (1 - frac) / frac if frac > 0 else float("nan")
        print(
            f"t = {t:.5f} / {self.until:g} s  step {steps}  {rate:.1f} steps/s  "
            f"ETA {eta:.0f} s  PPE it {iterations}  dt {dt:.3e} s",
            flush=True,
        )

    def frame(self, k: int, t: float) -> None:
        print(f"frame {k:6d} written at t = {t:.5f} s", flush=True)

    def stop(self) -> None:
        pass


class _RichReporter:
    def __init__(self, t0: float, until: float) -> None:
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            Progress,
            TextColumn,
            TimeRemainingColumn,
        )

        self.t0, self.until = t0, until
        self.progress = Progress(
            BarColumn(bar_width=16),
            TextColumn("t {task.fields[t]:.4f}/{task.fields[end]:g} s"),
            TextColumn("{task.fields[rate]:.1f} steps/s"),
            TextColumn("ETA"),
            TimeRemainingColumn(compact=True),
            TextColumn("PPE it {task.fields[it]}"),
            TextColumn("Δt {task.fields[dt]:.2e} s"),
            console=Console(stderr=True),
        )
        self.task = None
        self.wall0 = _time.perf_counter()

    def start(self) -> None:
        self.wall0 = _time.perf_counter()
        self.progress.start()
        self.task = self.progress.add_task(
            "run", total=max(self.until - self.t0, 1e-300), t=self.t0, end=self.until, rate=0.0, it="-", dt=0.0
        )

    def update(self, t: float, steps: int, iterations: Optional[int], dt: float) -> None:
        el = _time.perf_counter() - self.wall0
        self.progress.update(
            self.task,
            completed=t - self.t0,
            t=t,
            rate=steps / el if el > 0 else 0.0,
            it="-" if iterations is None else iterations,
            dt=dt,
        )

    def frame(self, k: int, t: float) -> None:
        pass

    def stop(self) -> None:
        if self.task is not None:
            self.progress.stop()
