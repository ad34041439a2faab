"""Many logs mapped at once: ``replay_log`` once per log in a worker process, on a local
process pool or on a Dask or Ray cluster, each log's results in a folder of its own.

    python -m fsgslam.batch LOG... --out DIR [--workers N] [--lidar-only] [--mode M]
        [--dask ADDRESS | --ray [ADDRESS]]

Every log runs in one worker call from start to end, so its results are those of a single
``replay_log`` call with the same options, bit for bit; the engine only decides where and
when. Dask and Ray are imported only when a cluster is given (``pip install
fsgslam[distributed]``).

Units: seconds (s) for times, milliseconds (ms) where a name says ``_ms``, metres and degrees
for the relations errors as ``relations_error`` gives them.
"""

from __future__ import annotations

import argparse
import csv
import importlib
import inspect
import json
import math
import multiprocessing
import os
import sys
import time
import types
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any, Optional, Union

import numpy as np
import numpy.typing as npt

from ._native import read_scans, relations_error, write_tum
from ._native import DEFAULT_SYSTEM, SYSTEMS, PipelineConfig
from .runs import Run, _relative, replay_log

#: Largest ``|t2 - t1|`` (s) of the relations counted as short ("within 10 s"), as
#: ``fsg_io::relations::SHORT_RELATIONS_S`` and the ``within_10s`` of ``fsg-cli replay``.
SHORT_RELATIONS_S = 10.0

_PathLike = Union[str, "os.PathLike[str]"]


@dataclass(frozen=True)
class LogResult:
    """What became of one log: a row of ``summary.csv``."""

    #: The log (absolute path).
    log: str
    #: Its results folder (absolute path).
    folder: str
    #: "ok" or "failed".
    status: str
    #: Why it failed ("" when ok).
    error: str = ""
    #: Scans that got an estimate (``len(Run.stamps)``).
    scans: int = 0
    #: Scans the pipeline refused (``len(Run.skipped)``).
    scans_refused: int = 0
    #: CPU time of the worker process in ``replay_log`` (s).
    cpu_s: float = 0.0
    #: Wall time of ``replay_log`` (s).
    wall_s: float = 0.0
    #: Relations matched to the trajectory, over all relations (None without a relations file).
    relations: Optional[int] = None
    #: Mean translation error over all matched relations (m).
    translation_m: Optional[float] = None
    #: Mean rotation error over all matched relations (deg).
    rotation_deg: Optional[float] = None
    #: Relations matched among those spanning at most ``SHORT_RELATIONS_S``.
    relations_10s: Optional[int] = None
    #: Mean translation error of those (m).
    translation_10s_m: Optional[float] = None
    #: Mean rotation error of those (deg).
    rotation_10s_deg: Optional[float] = None

    @property
    def ok(self) -> bool:
        """True when the log was mapped and its results written."""
        return self.status == "ok"

    @property
    def cpu_ms_per_scan(self) -> Optional[float]:
        """CPU time per estimated scan (ms); None without scans."""
        return 1e3 * self.cpu_s / self.scans if self.scans else None


@dataclass(frozen=True)
class _Task:
    """One log for a worker: plain strings and a dict, so that every engine can pickle it."""

    log: str
    folder: str
    options: dict[str, Any]


# --- the work of one log (runs in the worker) -------------------------------------------------


def _replay_one(task: _Task) -> LogResult:
    """Maps one log and writes its folder; never raises, a failure is its result's error."""
    folder = Path(task.folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        for stale in ("trajectory.tum", "odometry.tum", "summary.json"):
            (folder / stale).unlink(missing_ok=True)
        cpu0, wall0 = time.process_time(), time.perf_counter()
        run = replay_log(task.log, **task.options)
        cpu_s, wall_s = time.process_time() - cpu0, time.perf_counter() - wall0
        write_tum(folder / "trajectory.tum", run.stamps, run.poses)
        outputs = ["trajectory.tum"]
        if _write_odometry(folder / "odometry.tum", task):
            outputs.append("odometry.tum")
        rel_path = relations_beside(task.log)
        rel = None if rel_path is None else _relations_figures(rel_path, run)
        result = LogResult(
            task.log,
            task.folder,
            "ok",
            scans=len(run.stamps),
            scans_refused=len(run.skipped),
            cpu_s=cpu_s,
            wall_s=wall_s,
            **_relations_columns(rel),
        )
        _write_summary_json(folder, result, task.options, outputs, rel_path, rel)
        return result
    except Exception as e:  # noqa: BLE001 - a failed log is a row, not the batch's end
        failed = LogResult(task.log, task.folder, "failed", _message(e))
        try:
            _write_summary_json(folder, failed, task.options, [], None, None)
        except OSError:
            pass  # the folder itself could not be made: the row says why
        return failed


def _write_odometry(path: Path, task: _Task) -> bool:
    """Writes the wheel odometry the run was fed, as ``fsg-cli replay`` does: every fed scan
    that has odometry, at its own stamp, in the frame of the first odometry pose (m, m, rad).
    ``Run`` keeps no odometry, so the log's scans are read again, by the reader
    ``replay_log`` uses. False (nothing written) for a lidar-only run or a log without it."""
    if task.options.get("lidar_only"):
        return False
    stamps: list[float] = []
    poses: list[npt.NDArray[np.float64]] = []
    limit = task.options.get("max_scans")
    for k, s in enumerate(read_scans(task.log)):
        if limit is not None and k >= limit:
            break
        if s.odometry is not None:
            stamps.append(s.stamp)
            poses.append(np.asarray(s.odometry, dtype=np.float64))
    if not poses:
        return False
    rel = _relative(np.array(poses))
    rel[:, 2] = _wrap(rel[:, 2])
    write_tum(path, np.array(stamps, dtype=np.float64), rel)
    return True


def _wrap(a: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """Angles (rad) into (-π, π], those already there untouched (as ``fsg_core::wrap_angle``),
    so that a TUM quaternion's sign is the one fsg-cli writes."""
    w = np.mod(a, 2.0 * math.pi)
    w = np.where(w > math.pi, w - 2.0 * math.pi, w)
    return np.where((a > -math.pi) & (a <= math.pi), a, w)


def relations_beside(log: _PathLike) -> Optional[Path]:
    """``<stem>.relations`` beside the log (``intel.clf.bz2`` → ``intel.relations``), when it
    exists."""
    p = Path(log)
    rel = p.with_name(folder_name(p) + ".relations")
    return rel if rel.is_file() else None


def _relations_figures(path: Path, run: Run) -> dict[str, dict[str, Any]]:
    """``relations_error`` of the run's trajectory over all relations and over those spanning
    at most ``SHORT_RELATIONS_S``, without the per-relation arrays."""
    every = relations_error(path, run.stamps, run.poses)
    within = every.pop("within_10s")
    return {"all": _stats_only(every), "within_10s": _stats_only(within)}


def _stats_only(r: dict[str, Any]) -> dict[str, Any]:
    """A ``relations_error`` dict without its arrays, NaN (no relation) as None for JSON."""
    out: dict[str, Any] = _json_safe({k: v for k, v in r.items() if not k.startswith("errors_")})
    return out


def _json_safe(v: Any) -> Any:
    """NaN and infinities as None, numpy scalars as Python ones."""
    if isinstance(v, dict):
        return {k: _json_safe(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_json_safe(x) for x in v]
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def _relations_columns(rel: Optional[dict[str, dict[str, Any]]]) -> dict[str, Any]:
    """The relations fields of a ``LogResult``."""
    if rel is None:
        return {}
    a, s = rel["all"], rel["within_10s"]
    return {
        "relations": a["relations"],
        "translation_m": a["translation_m"]["mean"],
        "rotation_deg": a["rotation_deg"]["mean"],
        "relations_10s": s["relations"],
        "translation_10s_m": s["translation_m"]["mean"],
        "rotation_10s_deg": s["rotation_deg"]["mean"],
    }


def _write_summary_json(
    folder: Path,
    r: LogResult,
    options: dict[str, Any],
    outputs: list[str],
    rel_path: Optional[Path],
    rel: Optional[dict[str, dict[str, Any]]],
) -> None:
    """``summary.json`` of one log."""
    summary = {
        "log": r.log,
        "status": r.status,
        "error": r.error or None,
        "scans": r.scans,
        "scans_refused": r.scans_refused,
        "cpu_s": r.cpu_s,
        "wall_s": r.wall_s,
        "cpu_ms_per_scan": r.cpu_ms_per_scan,
        "options": options,
        "outputs": outputs,
        "relations": None if rel is None else {"file": str(rel_path), **rel},
    }
    with open(folder / "summary.json", "w") as f:
        json.dump(_json_safe(summary), f, indent=2)
        f.write("\n")


def _message(e: BaseException) -> str:
    """One line saying what went wrong."""
    text = " ".join(str(e).split())
    return f"{type(e).__name__}: {text}" if text else type(e).__name__


# --- the batch (runs in the caller) ------------------------------------------------------------


def replay_many(
    paths: Sequence[_PathLike],
    out_dir: _PathLike,
    workers: Optional[int] = None,
    cluster: Any = None,
    progress: bool = True,
    **replay_options: Any,
) -> list[LogResult]:
    """Maps every log of ``paths`` with ``replay_log(path, **replay_options)``, in parallel, and
    writes ``out_dir/<log name>/`` (``trajectory.tum``, ``odometry.tum`` when the run was fed
    wheel odometry, ``summary.json``) and ``out_dir/summary.csv``. Returns one ``LogResult``
    per log, in the order of ``paths``.

    ``workers``: most logs mapped at once (default: one per CPU core on the local pool, as
    many as the cluster takes on a cluster). ``cluster``: None for a local process pool, a
    ``dask.distributed.Client``, or ``"ray"`` / the ``ray`` module (``ray.init(address="auto")``
    when Ray is not initialised yet). ``progress``: one line per finished log on stderr.

    A log that fails (unreadable, no scans, an exception, its worker lost) is a "failed" row
    with its error and stops no other; only bad arguments raise (ValueError)."""
    given = _check_paths(paths)
    logs = [os.path.abspath(g) for g in given]
    options = _check_options(replay_options)
    if workers is not None and workers < 1:
        raise ValueError(f"workers must be at least 1, not {workers}")
    engine = _engine(cluster)
    out = Path(out_dir).absolute()
    out.mkdir(parents=True, exist_ok=True)
    tasks = [_Task(log, str(out / name), options) for log, name in zip(logs, unique_names(logs))]
    results: list[Optional[LogResult]] = [None] * len(tasks)
    for k, (i, r) in enumerate(engine(tasks, workers, cluster), start=1):
        results[i] = r
        if progress:
            print(_progress_line(k, len(tasks), given[i], r), file=sys.stderr, flush=True)
    done = [r for r in results if r is not None]
    write_summary_csv(out / "summary.csv", done)
    return done


def _check_paths(paths: Sequence[_PathLike]) -> list[str]:
    """The logs as given, as strings (the workers get them absolute: they may run in another
    folder); ValueError for a single path or none."""
    if isinstance(paths, (str, bytes, os.PathLike)):
        raise ValueError("paths must be a list of logs, not one path")
    logs = [os.fspath(p) for p in paths]
    if not logs:
        raise ValueError("paths is empty: no log to replay")
    return logs


def _check_options(options: dict[str, Any]) -> dict[str, Any]:
    """The ``replay_log`` options with their defaults filled in (what each summary.json
    records); ValueError for an unknown option or a system that cannot run, before any log is
    sent out."""
    params = inspect.signature(replay_log).parameters
    unknown = sorted(set(options) - (set(params) - {"path"}))
    if unknown:
        raise ValueError(f"unknown replay_log option(s): {', '.join(unknown)}")
    full = {
        name: options.get(name, p.default) for name, p in params.items() if name != "path"
    }
    # Recorded by its name: None is the default system.
    if full["mode"] is None:
        full["mode"] = DEFAULT_SYSTEM
    system = PipelineConfig.for_system(full["mode"]).system  # ValueError for an unknown name
    if full["lidar_only"] and system == "baseline":
        raise ValueError(
            "the baseline needs wheel odometry: lidar_only goes with mode='hierarchical' "
            "or 'paper'"
        )
    return full


def folder_name(log: _PathLike) -> str:
    """A log's file name without its extensions (``intel.clf.bz2`` → ``intel``); the whole name
    when it starts with a dot."""
    name = Path(log).name
    return name.split(".", 1)[0] or name


def unique_names(logs: Sequence[_PathLike]) -> list[str]:
    """``folder_name`` of each log, later repeats suffixed ``-2``, ``-3``, ... so that no two
    logs share a folder."""
    taken: set[str] = set()
    names = []
    for log in logs:
        base = folder_name(log)
        name, n = base, 1
        while name in taken:
            n += 1
            name = f"{base}-{n}"
        taken.add(name)
        names.append(name)
    return names


def _progress_line(k: int, n: int, path: _PathLike, r: LogResult) -> str:
    """``k/N LOG ok 12.3 s (N scans)`` or ``k/N LOG failed: why``."""
    if r.ok:
        return f"{k}/{n} {os.fspath(path)} ok {r.wall_s:.1f} s ({r.scans} scans)"
    return f"{k}/{n} {os.fspath(path)} failed: {r.error}"


#: The columns of summary.csv: the ``LogResult`` fields and the CPU time per scan (ms).
CSV_COLUMNS = [f.name for f in fields(LogResult)] + ["cpu_ms_per_scan"]


def write_summary_csv(path: _PathLike, results: Sequence[LogResult]) -> None:
    """One row per log; empty cells for what a log does not have (relations, a failed log's
    figures)."""
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=CSV_COLUMNS)
        w.writeheader()
        for r in results:
            row = {**asdict(r), "cpu_ms_per_scan": r.cpu_ms_per_scan}
            w.writerow({k: _csv_cell(v) for k, v in row.items()})


def _csv_cell(v: Any) -> Any:
    """None and NaN as an empty cell, floats to full precision."""
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return ""
    return repr(v) if isinstance(v, float) else v


# --- engines ------------------------------------------------------------------------------------

#: An engine: (tasks, workers, cluster) -> (task index, result) as the logs finish.
_Engine = Callable[[list[_Task], Optional[int], Any], Iterator[tuple[int, LogResult]]]


def _engine(cluster: Any) -> _Engine:
    """The engine ``cluster`` names; ValueError for anything else."""
    if cluster is None:
        return _run_pool
    if cluster == "ray" or (isinstance(cluster, types.ModuleType) and cluster.__name__ == "ray"):
        return _run_ray
    if _is_dask_client(cluster):
        return _run_dask
    raise ValueError(
        f"cluster must be None, a dask.distributed.Client, 'ray' or the ray module, not {cluster!r}"
    )


def _is_dask_client(cluster: Any) -> bool:
    """True for a ``distributed.Client``; dask is imported only when it is already loaded,
    since a Client cannot exist without it."""
    mod = sys.modules.get("distributed")
    return mod is not None and isinstance(cluster, mod.Client)


def _lost(task: _Task, e: BaseException) -> LogResult:
    """The result of a log whose worker call itself failed (the process died, the cluster lost
    it): nothing of it may be trusted, so the folder says it failed."""
    r = LogResult(task.log, task.folder, "failed", f"worker lost: {_message(e)}")
    try:
        Path(task.folder).mkdir(parents=True, exist_ok=True)
        _write_summary_json(Path(task.folder), r, task.options, [], None, None)
    except OSError:
        pass
    return r


def _run_pool(
    tasks: list[_Task], workers: Optional[int], cluster: Any
) -> Iterator[tuple[int, LogResult]]:
    """A local pool of spawned processes: a fresh interpreter per worker, no state of the
    caller's native module inherited by fork."""
    n = min(workers or os.cpu_count() or 1, len(tasks))
    ctx = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(max_workers=n, mp_context=ctx)
    try:
        futures: dict[Future[LogResult], int] = {
            pool.submit(_replay_one, t): i for i, t in enumerate(tasks)
        }
        for fut in as_completed(futures):
            i = futures[fut]
            try:
                yield i, fut.result()
            except Exception as e:  # noqa: BLE001 - e.g. BrokenProcessPool: the log is lost
                yield i, _lost(tasks[i], e)
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _run_dask(
    tasks: list[_Task], workers: Optional[int], client: Any
) -> Iterator[tuple[int, LogResult]]:
    """A Dask cluster: at most ``workers`` logs submitted at a time (all when None)."""
    distributed = importlib.import_module("distributed")
    window = workers or len(tasks)
    index: dict[Any, int] = {}

    def submit(i: int) -> Any:
        # pure=False: the same log twice is two runs, not one cached result.
        fut = client.submit(_replay_one, tasks[i], pure=False)
        index[fut.key] = i
        return fut

    queue = iter(range(len(tasks)))
    ac = distributed.as_completed([submit(i) for _, i in zip(range(window), queue)])
    for fut in ac:
        i = index.pop(fut.key)
        try:
            yield i, fut.result()
        except Exception as e:  # noqa: BLE001 - e.g. KilledWorker
            yield i, _lost(tasks[i], e)
        nxt = next(queue, None)
        if nxt is not None:
            ac.add(submit(nxt))


def _run_ray(
    tasks: list[_Task], workers: Optional[int], cluster: Any
) -> Iterator[tuple[int, LogResult]]:
    """Ray tasks of one CPU each: at most ``workers`` logs in flight (all when None)."""
    ray = cluster if isinstance(cluster, types.ModuleType) else importlib.import_module("ray")
    if not ray.is_initialized():
        ray.init(address="auto")
    remote = ray.remote(num_cpus=1)(_replay_one)
    window = workers or len(tasks)
    queue = iter(range(len(tasks)))
    pending: dict[Any, int] = {}
    for _, i in zip(range(window), queue):
        pending[remote.remote(tasks[i])] = i
    while pending:
        ready, _ = ray.wait(list(pending), num_returns=1)
        ref = ready[0]
        i = pending.pop(ref)
        try:
            yield i, ray.get(ref)
        except Exception as e:  # noqa: BLE001 - e.g. a crashed worker
            yield i, _lost(tasks[i], e)
        nxt = next(queue, None)
        if nxt is not None:
            pending[remote.remote(tasks[nxt])] = nxt


# --- command line ---------------------------------------------------------------------------------


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="fsgslam-replay-many",
        description="Replays many logs in parallel, one results folder per log and summary.csv.",
    )
    ap.add_argument("logs", nargs="+", metavar="LOG", help="logs (CARMEN, ROS MCAP, ...)")
    ap.add_argument("--out", required=True, metavar="DIR", help="folder of the results")
    ap.add_argument("--workers", type=int, default=None, metavar="N", help="logs at once")
    ap.add_argument("--mode", default=None, choices=SYSTEMS, help=f"the system (default: {DEFAULT_SYSTEM})")
    ap.add_argument("--lidar-only", action="store_true", help="ignore the logs' odometry")
    ap.add_argument("--range-mode", default=None, help="e.g. 8m, 80m (default: inferred)")
    ap.add_argument("--max-scans", type=int, default=None, metavar="N", help="scans per log")
    ap.add_argument("--quiet", action="store_true", help="no line per finished log")
    where = ap.add_mutually_exclusive_group()
    where.add_argument("--dask", metavar="ADDRESS", help="a Dask scheduler, e.g. tcp://host:8786")
    where.add_argument(
        "--ray", nargs="?", const="auto", metavar="ADDRESS", help="a Ray cluster (default: auto)"
    )
    return ap


def main(argv: Optional[Sequence[str]] = None) -> int:
    """``fsgslam-replay-many``: 0 when every log was mapped, 1 when any failed, 2 for bad
    arguments."""
    ap = _parser()
    a = ap.parse_args(argv)
    options: dict[str, Any] = {"mode": a.mode, "lidar_only": a.lidar_only}
    if a.range_mode is not None:
        options["range_mode"] = a.range_mode
    if a.max_scans is not None:
        options["max_scans"] = a.max_scans
    client: Any = None
    try:
        if a.dask is not None:
            client = importlib.import_module("distributed").Client(a.dask)
            cluster: Any = client
        elif a.ray is not None:
            cluster = importlib.import_module("ray")
            if not cluster.is_initialized():
                cluster.init(address=a.ray)
        else:
            cluster = None
        results = replay_many(
            a.logs, a.out, workers=a.workers, cluster=cluster, progress=not a.quiet, **options
        )
    except (ValueError, ImportError) as e:
        ap.exit(2, f"{ap.prog}: error: {_message(e)}\n")
    finally:
        if client is not None:
            client.close()
    failed = sum(not r.ok for r in results)
    csv_path = Path(a.out) / "summary.csv"
    logs = f"{len(results)} log" + ("" if len(results) == 1 else "s")
    print(f"{logs}: {len(results) - failed} ok, {failed} failed ({csv_path})", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    # Through the package, not this __main__ copy: the workers unpickle the functions and the
    # LogResult class as fsgslam.batch, which they import.
    from fsgslam.batch import main as _main

    sys.exit(_main())
