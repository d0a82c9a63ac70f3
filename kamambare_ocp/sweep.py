"""Design sweeps and multi-start on Dask: many solves of one problem, one table.

Every point of a sweep (:mod:`kamambare_ocp.sweep_spec`) is one task on a
:class:`distributed.Client`: a :class:`~distributed.LocalCluster` on this machine by default
(one single-threaded worker process per core) or any running scheduler by address.  A worker
solves the point with :func:`~kamambare_ocp.results.solve_problem` and writes its result
directory with :func:`~kamambare_ocp.results.save_result` (the same files as a single solve) into
a scratch folder; the directory's files come back to the client, which renames them into
``<out>/<sweep>/points/<id>/`` atomically, so a sweep works the same on a cluster of machines
that share no disk.  A failed point is a row with its status; ``resume`` skips every point whose
directory is complete, keyed by the hash of the resolved problem.

Warm starts (``warm_start``, off by default): a point is started from the solution of the
nearest solved point (in the varied values, normalised to [0, 1] per field), interpolated onto
its grid; the points are handed out nearest-first so that neighbours are solved before they
are needed.  Cold, every row is the single solve of its point whatever the workers and the
order; warm, fewer iterations, but a problem with several local optima (the swing) can land in
another one (benchmarks/bench_sweep.py measures both).
"""

from __future__ import annotations

import contextlib
import io
import json
import logging
import os
import shutil
import sys
import tempfile
import time
import traceback
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from . import atomic
from .errors import InputError
from .ocp import strategies
from .ocp.strategies import MultiStart
from .results import SUMMARY, StageResult, save_result, solve_problem
from .spec import Problem
from .sweep_spec import SweepPoint, load_sweep, points_from_overrides
from .transcription import Grid, Guess, interpolate_guess
from .verification import Tolerances, tolerances_from

#: ``solve``'s acceptance of every point (``verify``'s defaults: 1 mm, 10 mrad).
DEFAULT_TOLERANCES = Tolerances()

if TYPE_CHECKING:  # pragma: no cover
    from distributed import Client

    from .ocp.stage import Stage

POINTS = "points"
TABLE_CSV = "sweep.csv"
TABLE_PARQUET = "sweep.parquet"
SWEEP_SUMMARY = "sweep_summary.json"
SEED_FILE = "solution_seed.npz"


# ------------------------------------------------------------------------------ warm starts
@dataclass
class Seed:
    """A solved point's states, algebraic variables and controls on its grid (warm start).

    ``x`` (nx, P), ``z`` (nz, P), ``u`` (nu, P) in SI units on the points of ``grid``.
    Calling it with an OCP returns the guess interpolated onto that OCP's grid (time scaled
    to its duration); a seed of another variable layout gives the OCP's own initial guess.
    """

    grid: Grid
    x: np.ndarray
    z: np.ndarray
    u: np.ndarray

    def __call__(self, ocp: Stage) -> Guess:
        d = ocp.dae
        if (self.x.shape[0], self.z.shape[0], self.u.shape[0]) != (d.nx, d.nz, d.nu):
            return ocp.initial_guess()
        return interpolate_guess(Guess(self.x, self.z, self.u), self.grid, ocp.grid)

    def to_bytes(self) -> bytes:
        """The seed as an ``.npz`` file (arrays and the grid's fields)."""
        buf = io.BytesIO()
        g = self.grid
        np.savez_compressed(
            buf,
            x=self.x,
            z=self.z,
            u=self.u,
            method=np.array(g.method),
            degree=g.degree,
            intervals=g.intervals,
            duration=g.duration,
            tau=g.tau,
            t=g.t,
            interval_of_point=g.interval_of_point,
        )
        return buf.getvalue()

    @classmethod
    def from_file(cls, path: Path) -> Seed | None:
        """Read a seed written by :meth:`to_bytes`; ``None`` if there is none."""
        try:
            with np.load(path) as f:
                grid = Grid(
                    str(f["method"]),
                    int(f["degree"]),
                    int(f["intervals"]),
                    float(f["duration"]),
                    f["tau"],
                    f["t"],
                    f["interval_of_point"],
                )
                return cls(grid, f["x"], f["z"], f["u"])
        except (OSError, KeyError, ValueError):
            return None


# ------------------------------------------------------------------------------ one point
@dataclass
class PointOutcome:
    """What a worker sends back for one point.

    ``files`` are the point's result directory (file name -> content), ``directory`` its name
    (``<id>`` or ``<id>.failed``); both empty when the point raised before a result existed.
    """

    index: int
    key: str
    status: str
    success: bool
    summary: dict[str, Any] | None
    directory: str
    files: dict[str, bytes] = field(default_factory=dict)
    seed: Seed | None = None
    error: str | None = None
    wall_time_s: float = 0.0
    worker: str = ""


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except (ImportError, ValueError):
        return f"pid {os.getpid()}"


def solve_point(
    point: SweepPoint,
    seed: Seed | None = None,
    seed_from: str | None = None,
    plots: bool = False,
    sweep: str = "sweep",
    tolerance: Tolerances | None = DEFAULT_TOLERANCES,
) -> PointOutcome:
    """Solve one point and render its result directory (runs on a worker; never raises)."""
    t0 = time.perf_counter()
    worker = _worker_name()
    meta = {
        "sweep": sweep,
        "index": point.index,
        "key": point.key,
        "values": point.values,
        "warm_start_from": seed_from,
        "worker": worker,
    }
    try:
        result = solve_problem(point.problem, verify=False, guess=seed)
    except InputError as exc:  # e.g. limits that cannot hold the robot at this point
        return PointOutcome(
            point.index, point.key, "bad_input", False, None, "", error=str(exc), worker=worker
        )
    except Exception as exc:  # noqa: BLE001 - a failed point is a row, never a lost sweep
        last = traceback.extract_tb(exc.__traceback__)[-1]
        msg = f"{exc.__class__.__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
        return PointOutcome(
            point.index,
            point.key,
            "error",
            False,
            None,
            "",
            error=f"{msg} ({Path(last.filename).name}:{last.lineno})",
            wall_time_s=time.perf_counter() - t0,
            worker=worker,
        )
    meta["wall_time_s"] = time.perf_counter() - t0
    result.summary["sweep_point"] = meta
    files, directory = _render(result, plots, tolerance)
    new_seed = None
    if result.success and result.solution is not None:
        s = result.solution
        new_seed = Seed(s.grid, s.x, s.z, s.u)
        files[SEED_FILE] = new_seed.to_bytes()
    return PointOutcome(
        point.index,
        point.key,
        str(result.summary["status"]),
        result.success,
        result.summary,
        directory,
        files,
        new_seed,
        wall_time_s=meta["wall_time_s"],
        worker=worker,
    )


def _render(
    result: StageResult, plots: bool, tolerance: Tolerances | None
) -> tuple[dict[str, bytes], str]:
    """The result directory's files, written by :func:`save_result` into a scratch folder (with
    ``tolerance`` re-simulated and accepted or not, as a single solve: ``<id>.unverified``)."""
    with tempfile.TemporaryDirectory(prefix="kamambare-point-") as tmp:
        render = None
        if plots:
            from .plots import render_result

            render = render_result
        final = save_result(result, tmp, force=True, render=render, tolerance=tolerance)
        files = {
            str(p.relative_to(final)): p.read_bytes()
            for p in sorted(final.rglob("*"))
            if p.is_file()
        }
        return files, final.name


def _write_point(points_dir: Path, outcome: PointOutcome) -> Path | None:
    """Write a point's files under ``points_dir/<directory>`` atomically, under the point's
    lock (:func:`kamambare_ocp.atomic.name_lock`); ``None`` if the point has no directory.

    The files go to a temporary directory that replaces the old one in one step
    (:func:`kamambare_ocp.atomic.replace_dir`); what an interrupted writer left is removed first.
    """
    if not outcome.directory:
        return None
    name = outcome.directory
    final = atomic.inside(points_dir, name, "sweep point")
    with atomic.name_lock(points_dir, name):
        atomic.clean_stale(points_dir, name, lambda _msg: None)
        tmp = atomic.make_temp_dir(points_dir, name)
        try:
            for rel, data in outcome.files.items():
                (tmp / rel).parent.mkdir(parents=True, exist_ok=True)
                (tmp / rel).write_bytes(data)
            atomic.replace_dir(tmp, final)
        finally:
            if tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)
    return final


def completed_points(points_dir: Path) -> dict[str, tuple[Path, dict[str, Any]]]:
    """Complete point directories by problem key: ``{key: (directory, summary)}``.

    A directory is complete when its ``summary.json`` reads and names its key (directories are
    renamed into place only when every file is written).
    """
    out: dict[str, tuple[Path, dict[str, Any]]] = {}
    if not points_dir.is_dir():
        return out
    for d in sorted(points_dir.iterdir()):
        if d.name.startswith(".") or not d.is_dir():
            continue
        try:
            summary = json.loads((d / SUMMARY).read_text())
            key = summary["sweep_point"]["key"]
        except (OSError, ValueError, KeyError, TypeError):
            continue
        if (d / "trajectory.csv").is_file():
            out[str(key)] = (d, summary)
    return out


# ------------------------------------------------------------------------------ the cluster
def local_workers() -> int:
    """Cores this process may use (the default number of local workers)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


@contextlib.contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None) -> Iterator[Client]:
    """A client of the scheduler at ``scheduler``, or of a new :class:`LocalCluster`.

    The local cluster has ``workers`` (default: one per core) worker processes of one thread
    each (a solve is single-threaded work), listening on 127.0.0.1 only.
    Raises :class:`InputError` if the scheduler cannot be reached.
    """
    from distributed import Client, LocalCluster

    if workers is not None and workers < 1:
        raise InputError("--workers", f"needs at least 1 worker, got {workers}")
    if scheduler:
        try:
            client = Client(scheduler, timeout=30)
        except (OSError, TimeoutError, ValueError) as exc:
            raise InputError("--scheduler", f"cannot connect to {scheduler} ({exc})") from None
        try:
            yield client
        finally:
            client.close()
        return
    cluster = LocalCluster(
        n_workers=workers or local_workers(),
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address="127.0.0.1:0",  # the scheduler's HTTP server: loopback, any free port
        silence_logs=logging.ERROR,
    )
    client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


def _threads(client: Client) -> int:
    try:
        return max(1, sum(client.nthreads().values()))
    except Exception:  # noqa: BLE001 - a scheduler between workers: hand out one at a time
        return 1


# ------------------------------------------------------------------------------ scheduling
def coordinates(points: list[SweepPoint]) -> np.ndarray:
    """Varied values scaled to [0, 1] per field, ``(n_points, n_fields)``.

    Numbers are scaled by their range; other values (lists, words) by the rank of their distinct
    values.
    """
    if not points:
        return np.zeros((0, 0))
    fields = list(points[0].values)
    out = np.zeros((len(points), len(fields)))
    for j, f in enumerate(fields):
        vals = [p.values.get(f) for p in points]
        if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
            col = np.array(vals, float)
        else:
            distinct = sorted({json.dumps(v, sort_keys=True) for v in vals})
            col = np.array([distinct.index(json.dumps(v, sort_keys=True)) for v in vals], float)
        span = col.max() - col.min()
        out[:, j] = (col - col.min()) / span if span > 0 else 0.0
    return out


def next_point(
    todo: list[int], coords: np.ndarray, seeded: list[int], running: list[int]
) -> tuple[int, int | None]:
    """The point to start next and the solved point to seed it from.

    Of the waiting points that are at least as near to a solved point as to any point in
    flight, the one nearest to a solved point (ties: the lowest index), seeded from that one.
    If there is none, the waiting point farthest from those in flight (the first point when
    nothing runs) starts cold: a neighbour that is being solved is a better seed than a far one.
    """
    if seeded:
        d_seed = np.linalg.norm(coords[todo][:, None, :] - coords[seeded][None, :, :], axis=2)
        near = d_seed.min(axis=1)
        if running:
            d_run = np.linalg.norm(
                coords[todo][:, None, :] - coords[running][None, :, :], axis=2
            ).min(axis=1)
            near = np.where(near <= d_run + 1e-12, near, np.inf)
        if np.isfinite(near).any():
            i = int(np.argmin(near))
            return todo[i], seeded[int(np.argmin(d_seed[i]))]
    if not running:
        return todo[0], None
    d = np.linalg.norm(coords[todo][:, None, :] - coords[running][None, :, :], axis=2)
    return todo[int(np.argmax(d.min(axis=1)))], None


@dataclass
class SweepRun:
    """The outcome of :func:`run_points`: the table and what it took."""

    table: Any
    solved: int
    resumed: int
    wall_time_s: float
    workers: int
    warm_start: bool

    @property
    def failed(self) -> int:
        return sum(1 for r in self.table.rows if not r.get("success"))

    @property
    def unverified(self) -> int:
        """Converged points whose re-simulation failed the acceptance (``<id>.unverified``)."""
        return sum(1 for r in self.table.rows if r.get("success") and r.get("accepted") is False)

    @property
    def solves_per_minute(self) -> float:
        return 60.0 * self.solved / self.wall_time_s if self.wall_time_s > 0 else 0.0


def _progress(total: int, enabled: bool) -> Any:
    from tqdm import tqdm

    return tqdm(total=total, unit="point", file=sys.stderr, disable=not enabled, dynamic_ncols=True)


def _collect(fut: Any, point: SweepPoint) -> PointOutcome:
    """A finished task's outcome; a lost worker or a task error becomes a failed outcome."""
    try:
        return fut.result()
    except Exception as exc:  # noqa: BLE001 - e.g. KilledWorker: the point is a failed row
        status = "worker_lost" if exc.__class__.__name__ == "KilledWorker" else "error"
        return PointOutcome(
            point.index, point.key, status, False, None, "", error=f"{exc.__class__.__name__}"
        )


def _row(
    point: SweepPoint,
    summary: dict[str, Any] | None,
    *,
    status: str,
    source: str,
    directory: str,
    error: str | None = None,
) -> dict[str, Any]:
    from .sweep_table import summary_row

    meta = (summary or {}).get("sweep_point") or {}
    row: dict[str, Any] = {
        "point": directory or point.point_id,
        "index": point.index,
        "key": point.key,
        **point.values,
        "status": status,
        "success": bool(summary and summary.get("success")),
        "source": source,
        "error": error,
        "warm_start_from": meta.get("warm_start_from"),
    }
    if summary:
        row.update(summary_row(summary))
    row["wall_time_s"] = meta.get("wall_time_s")
    return row


def _resumed(
    points: list[SweepPoint], points_dir: Path | None
) -> tuple[dict[int, dict[str, Any]], dict[int, Seed]]:
    """Rows and warm-start seeds of the points already complete under ``points_dir``.

    A complete directory found under another index (the sweep file changed) is renamed to the
    point's ``<index>_<key>``; its content is kept as it is.
    """
    rows: dict[int, dict[str, Any]] = {}
    seeds: dict[int, Seed] = {}
    done = completed_points(points_dir) if points_dir is not None else {}
    for p in points:
        if p.key not in done:
            continue
        d, summary = done[p.key]
        suffix = d.name[d.name.find(".") :] if "." in d.name else ""
        name = p.point_id + suffix
        if d.name != name and not (d.parent / name).exists():
            d = d.rename(d.parent / name)  # the same solve at another index of the sweep
        status = str(summary.get("status"))
        rows[p.index] = _row(p, summary, status=status, source="resumed", directory=d.name)
        seed = Seed.from_file(d / SEED_FILE) if summary.get("success") else None
        if seed is not None:
            seeds[p.index] = seed
    return rows, seeds


def run_points(
    points: list[SweepPoint],
    client: Client,
    out_dir: str | Path | None = None,
    *,
    sweep: str = "sweep",
    warm_start: bool = False,
    resume: bool = False,
    plots: bool = False,
    progress: bool = False,
    tolerance: Tolerances | None = DEFAULT_TOLERANCES,
) -> SweepRun:
    """Solve validated points on ``client``; write each under ``out_dir/points/`` if given.

    With ``resume`` the points whose directories are complete are read back, not solved.
    With ``warm_start`` at most one point per worker thread is in flight and each new point is
    seeded from its nearest solved neighbour (:func:`next_point`); without it every point is
    submitted at once, cold.  Returns the table (rows in point order) and the counts.
    """
    from .sweep_table import SweepTable, sort_rows

    t0 = time.perf_counter()
    points_dir = Path(out_dir) / POINTS if out_dir is not None else None
    if points_dir is not None:
        points_dir.mkdir(parents=True, exist_ok=True)
    rows, seeds = _resumed(points, points_dir if resume else None)
    resumed = len(rows)
    job = _Dispatch(client, points, seeds, warm_start, (plots, sweep, tolerance))
    job.todo = [p.index for p in points if p.index not in rows]
    bar = _progress(len(points), progress)
    bar.update(resumed)
    failed = sum(1 for r in rows.values() if not r["success"])
    try:
        while job.todo or job.running:
            job.fill()
            point, outcome = job.take()
            written = _write_point(points_dir, outcome) if points_dir is not None else None
            rows[point.index] = _row(
                point,
                outcome.summary,
                status=outcome.status,
                source="solved",
                directory=written.name if written is not None else outcome.directory,
                error=outcome.error,
            )
            failed += not outcome.success
            bar.update(1)
            bar.set_postfix_str(f"failed {failed}, running {len(job.running)}")
    except BaseException:
        job.cancel()
        raise
    finally:
        bar.close()
    table = SweepTable(sort_rows(rows.values()), tuple(points[0].values) if points else ())
    return SweepRun(
        table,
        len(points) - resumed,
        resumed,
        time.perf_counter() - t0,
        _threads(client),
        warm_start,
    )


class _Dispatch:
    """The points in flight on a Dask client: which to submit next and with which seed.

    With ``warm_start`` at most one point per worker thread runs and each new point is seeded
    from its nearest solved neighbour (:func:`next_point`); otherwise every point is submitted
    at once, cold.  ``options``: ``(plots, sweep, tolerance)`` of :func:`solve_point`.
    """

    def __init__(
        self,
        client: Client,
        points: list[SweepPoint],
        seeds: dict[int, Seed],
        warm_start: bool,
        options: tuple[bool, str, Tolerances | None],
    ) -> None:
        from distributed import as_completed

        self.client, self.seeds, self.warm_start, self.options = client, seeds, warm_start, options
        self.by_index = {p.index: p for p in points}
        width = len(points[0].values) if points else 0
        self.coords = np.zeros((max(self.by_index, default=-1) + 1, width))
        self.coords[[p.index for p in points]] = coordinates(points)
        self.todo: list[int] = []
        self.running: dict[Any, int] = {}
        self.queue = as_completed()

    def fill(self) -> None:
        """Submit points until every slot (one per worker thread when warm) is busy."""
        slots = _threads(self.client) if self.warm_start else len(self.todo) + len(self.running)
        while self.todo and len(self.running) < slots:
            seeded = list(self.seeds) if self.warm_start else []
            i, src = next_point(self.todo, self.coords, seeded, list(self.running.values()))
            self.todo.remove(i)
            fut = self.client.submit(
                solve_point,
                self.by_index[i],
                self.seeds.get(src) if src is not None else None,
                self.by_index[src].point_id if src is not None else None,
                *self.options,
                pure=False,
            )
            self.running[fut] = i
            self.queue.add(fut)

    def take(self) -> tuple[SweepPoint, PointOutcome]:
        """The next finished point and its outcome (its seed kept for its neighbours)."""
        fut = next(self.queue)
        point = self.by_index[self.running.pop(fut)]
        outcome = _collect(fut, point)
        if outcome.seed is not None:
            self.seeds[point.index] = outcome.seed
        return point, outcome

    def cancel(self) -> None:
        """Cancel every point still in flight."""
        for f in self.running:
            f.cancel()


@contextlib.contextmanager
def _client_or_local(client: Client | None, workers: int | None) -> Iterator[Client]:
    if client is not None:
        yield client
    else:
        with dask_client(None, workers) as c:
            yield c


def run_sweep(
    base_problem: Problem,
    overrides_list: list[dict[str, Any]],
    client: Client | None = None,
    *,
    name: str = "sweep",
    out: str | Path | None = None,
    warm_start: bool = False,
    resume: bool = False,
    plots: bool = False,
    progress: bool = False,
    workers: int | None = None,
    tolerance: Tolerances | None = DEFAULT_TOLERANCES,
) -> Any:
    """Solve ``base_problem`` with each ``{dotted field: value}`` of ``overrides_list``.

    Every point is validated before anything runs (:class:`InputError` names the point and
    the field).  ``client`` is the user's own Dask client; without one a local cluster of
    ``workers`` processes is started for the call.  With ``out`` the points are written under
    ``out/points/`` and the table, its Parquet twin, ``sweep_summary.json`` and the figures under
    ``out``.  Returns the :class:`~kamambare_ocp.sweep_table.SweepTable`.
    """
    points = points_from_overrides(base_problem, overrides_list, name)
    with _client_or_local(client, workers) as c:
        run = run_points(
            points,
            c,
            out,
            sweep=name,
            warm_start=warm_start,
            resume=resume,
            plots=plots,
            progress=progress,
            tolerance=tolerance,
        )
    if out is not None:
        write_outputs(Path(out), run, {"name": name, "base_problem": base_problem.name})
    return run.table


def write_outputs(root: Path, run: SweepRun, info: dict[str, Any]) -> list[Path]:
    """The table (CSV, Parquet if pyarrow is there), ``sweep_summary.json`` and the figures."""
    from .sweep_plots import plot_sweep

    root.mkdir(parents=True, exist_ok=True)
    paths = [run.table.write_csv(root / TABLE_CSV)]
    pq = run.table.write_parquet(root / TABLE_PARQUET)
    if pq is not None:
        paths.append(pq)
    ok = [r for r in run.table.rows if r.get("success")]
    best = min(ok, key=lambda r: r["objective_J"]) if ok else None
    summary = {
        **info,
        "varied_fields": list(run.table.fields),
        "points": len(run.table),
        "solved_in_this_run": run.solved,
        "resumed": run.resumed,
        "succeeded": len(ok),
        "failed": run.failed,
        "unverified": run.unverified,
        # accepted on their closed-loop execution (open-loop unstable, verify's rule)
        "verified_in_closed_loop": [
            r["point"]
            for r in run.table.rows
            if str(r.get("verified_by") or "").startswith("closed loop")
        ],
        "workers": run.workers,
        "warm_start": run.warm_start,
        "wall_time_s": run.wall_time_s,
        "solves_per_minute": run.solves_per_minute,
        "best_point": best["point"] if best else None,
        "best_objective_J": best["objective_J"] if best else None,
    }
    (root / SWEEP_SUMMARY).write_text(json.dumps(summary, indent=2) + "\n")
    paths.append(root / SWEEP_SUMMARY)
    paths.extend(plot_sweep(run.table, root))
    return paths


def run_sweep_file(
    path: str | Path,
    out_root: str | Path = "results",
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    resume: bool = False,
    force: bool = False,
    plots: bool = False,
    progress: bool = True,
    warm_start: bool | None = None,
    tolerance: Tolerances | None = DEFAULT_TOLERANCES,
) -> tuple[SweepRun, list[Path]]:
    """Run a sweep file (``kamambare-ocp sweep``): validate, solve, write; returns the run."""
    spec, _base, points = load_sweep(path)
    root = Path(out_root) / spec.name
    if root.exists() and any(root.iterdir()) and not (resume or force):
        raise InputError(
            str(root), "a sweep result exists; use --resume to continue it or --force to redo it"
        )
    if force and root.exists():
        shutil.rmtree(root)
    with dask_client(scheduler, workers) as client:
        run = run_points(
            points,
            client,
            root,
            sweep=spec.name,
            warm_start=spec.warm_start if warm_start is None else warm_start,
            resume=resume,
            plots=plots,
            progress=progress,
            tolerance=tolerance,
        )
    info = {"name": spec.name, "sweep_file": str(path), "base_problem": spec.problem}
    return run, write_outputs(root, run, info)


# ------------------------------------------------------------------------------ multi-start
@dataclass(frozen=True)
class PerturbedStart:
    """Start ``run`` of a multi-start: run 0 is the default guess, run k the k-th perturbation.

    The perturbations are the ones :func:`~kamambare_ocp.results.solve_problem` draws in turn
    (``numpy.random.default_rng(seed).normal(0, scale, n_joints)``, rad), so the runs on a
    cluster are the serial runs.
    """

    seed: int
    run: int
    scale: float

    def __call__(self, ocp: Stage) -> Guess:
        if self.run == 0:
            return ocp.initial_guess()
        perts = MultiStart(self.run, self.seed, self.scale).perturbations(ocp.n_joints)
        return ocp.initial_guess(perts[-1])


def _solve_start(problem: Problem, start: PerturbedStart) -> StageResult | str:
    """One start (on a worker); an exception comes back as its message."""
    try:
        return solve_problem(problem, guess=start)
    except InputError:
        raise
    except Exception as exc:  # noqa: BLE001 - one lost start is a failed start, not a lost solve
        return f"{exc.__class__.__name__}: {exc}"


def multistart_report(objectives: list[float | None], workers: int) -> dict[str, Any]:
    """Best, median, worst and spread (J) of the converged starts (``None`` for failed ones),
    as the serial multi-start reports them, and the engine."""
    return {**strategies.multistart_report(objectives), "engine": "dask", "workers": workers}


def multistart_on_cluster(
    problem: Problem, client: Client, *, log: Callable[[str], None] | None = None
) -> tuple[StageResult, dict[str, Any]]:
    """The problem's multi-start (``multistart.runs`` perturbed starts + the default one) farmed
    out to ``client``'s workers; returns the best result and the spread report.

    The best result's ``summary["multistart"]`` is the report and its ``summary["problem"]`` the
    problem as given (each start solves it with ``multistart.runs = 0``).
    """
    say = log or (lambda _m: None)
    ms = problem.multistart
    single = problem.with_overrides(multistart={"runs": 0})
    futures = [
        client.submit(_solve_start, single, PerturbedStart(ms.seed, k, ms.perturbation), pure=False)
        for k in range(ms.runs + 1)
    ]
    results = client.gather(futures)
    objectives: list[float | None] = []
    best: StageResult | None = None
    for k, r in enumerate(results):
        if isinstance(r, str):
            say(f"start {k}: {r}")
            objectives.append(None)
            continue
        say(f"start {k}: {r.summary['status']}, objective {r.objective:.6g} J")
        objectives.append(r.objective if r.success else None)
        if best is None or (r.success and (not best.success or r.objective < best.objective)):
            best = r
    if best is None:
        raise RuntimeError(f"every start raised: {results[0]}")
    report = multistart_report(objectives, _threads(client))
    best.summary["multistart"] = report
    best.summary["problem"] = problem.model_dump(mode="json")
    return best, report


def solve_on_cluster(
    problem: Problem,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    log: Callable[[str], None] | None = None,
) -> StageResult:
    """``solve --workers/--scheduler``: the multi-start on Dask (a plain solve without one)."""
    if problem.multistart.runs == 0:
        return solve_problem(problem, log=log)
    with dask_client(scheduler, workers) as client:
        best, _ = multistart_on_cluster(problem, client, log=log)
    return best


# ------------------------------------------------------------------------------ command line
def cli_sweep(args: Any) -> int:
    """``kamambare-ocp sweep``: 0 if every point converged and passed the re-simulation, 3 if
    any did not converge, else 4 if any failed the re-simulation (every point is in the table)."""
    from .errors import EXIT_OK, EXIT_SOLVER_FAILED, EXIT_VERIFY_FAILED

    run, paths = run_sweep_file(
        args.file,
        args.out,
        scheduler=args.scheduler,
        workers=args.workers,
        resume=args.resume,
        force=args.force,
        plots=args.plots,
        progress=not args.quiet,
        warm_start=True if args.warm else False if args.cold else None,
        tolerance=None if args.no_verify else tolerances_from(args),
    )
    n = len(run.table)
    closed = sum(str(r.get("verified_by") or "").startswith("closed") for r in run.table.rows)
    print(
        f"points         {n}: {n - run.failed} converged, {run.failed} failed, "
        f"{run.unverified} unverified ({run.solved} solved, {run.resumed} resumed)"
        + (f"; {closed} verified in closed loop (open-loop unstable)" if closed else "")
    )
    print(
        f"time           {run.wall_time_s:.1f} s on {run.workers} worker(s), "
        f"{run.solves_per_minute:.1f} solves/min"
    )
    for p in paths:
        print(f"written        {p}")
    if run.failed:
        bad = [r for r in run.table.rows if not r.get("success")]
        for r in bad[:10]:
            print(
                f"kamambare-ocp: point {r['point']} failed: {r['status']}"
                + (f" ({r['error']})" if r.get("error") else ""),
                file=sys.stderr,
            )
        return EXIT_SOLVER_FAILED
    if run.unverified:
        for r in [r for r in run.table.rows if r.get("accepted") is False][:10]:
            print(f"kamambare-ocp: point {r['point']}: {r.get('acceptance')}", file=sys.stderr)
        return EXIT_VERIFY_FAILED
    return EXIT_OK


__all__ = [
    "PerturbedStart",
    "PointOutcome",
    "Seed",
    "SweepRun",
    "cli_sweep",
    "completed_points",
    "coordinates",
    "dask_client",
    "multistart_on_cluster",
    "multistart_report",
    "next_point",
    "run_points",
    "run_sweep",
    "run_sweep_file",
    "solve_on_cluster",
    "solve_point",
]
