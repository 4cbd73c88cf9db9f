"""Offline runs in parallel: one process (as before), a pool of local processes, or a Dask cluster.

A run of a job is a :class:`SeedTask`: the scenario's text, a seed and the options of
:func:`lab.offline.run_offline`. :func:`run_seed_task`, a top-level function, flies it
without history and returns a small dict (the metrics, never the per-scan history), so
only the task and that dict cross a process boundary. Three backends run a list of tasks
and hand each result, ok or failed, to a callback as soon as it is known:

- :class:`SerialBackend`: in this process, one after another (``--workers 1``);
- :class:`LocalPool`: ``K`` processes of a :class:`concurrent.futures.ProcessPoolExecutor`
  started with ``spawn`` (``--workers K``);
- :class:`DaskBackend`: a Dask ``distributed`` scheduler (``--scheduler ADDRESS``), or a
  ``LocalCluster`` of two single-threaded worker processes on this machine
  (``--scheduler local``). Dask is the ``cluster`` extra: ``pip install '.[cluster]'``.

Worker processes use one thread each for numba and for BLAS: ``NUMBA_NUM_THREADS``,
``OMP_NUM_THREADS``, ``OPENBLAS_NUM_THREADS`` and ``MKL_NUM_THREADS`` are 1 in
``os.environ`` while the workers are started (:func:`worker_environment`), because a
spawned child imports numpy (re-importing the parent's main module) before any initializer
could set them. Each worker loads (or, on a cold cache, compiles) the numba kernels once
before its first seed (:func:`prepare_worker`); on a Dask cluster reached by address, a
worker without ``NUMBA_CACHE_DIR`` caches them in its own temporary directory (local disk).

Failures: a seed whose task raises, or whose worker process dies under it, is tried once
more; a second failure records it as failed, with the error. In a local pool a dying worker
breaks the whole pool, so every seed in flight then is a suspect and is retried alone in a
fresh one-process pool (a seed is failed only after dying alone too); on Dask, ``retries=1``
on submit covers an exception, and the scheduler's ``distributed.scheduler.allowed-failures``
(1 on the ``LocalCluster`` started here; the scheduler's own setting, 3 by default, on a
cluster reached by address) the deaths of workers.

Test hook (documented in ``docs/evaluation.md``):
``SWARM_GCS_TEST_CRASH=SEED:TIMES[,SEED:TIMES...]:DIR`` makes the task of seed ``SEED``, in
a worker process only, call ``os._exit(86)`` 0.3 s into its first ``TIMES`` attempts,
counted by marker files in ``DIR``.

This module imports neither numpy nor the project at import time, so a worker that
unpickles a task has set its environment before either is loaded.
"""

from __future__ import annotations

import hashlib
import os
import socket
import sys
import tempfile
import threading
import time
import traceback
from collections import deque
from contextlib import contextmanager
from dataclasses import dataclass

__all__ = ["LOCAL_CLUSTER_CONFIG", "TIMING_FIELDS", "WORKER_ENV", "DaskBackend", "LocalPool", "SeedTask",
           "SerialBackend", "comparable", "default_workers", "make_backend", "prepare_worker", "run_seed_task",
           "worker_environment"]

#: Metrics measured on the wall clock: they differ between two runs of the same seed, all
#: others are equal (compare runs with :func:`comparable`).
TIMING_FIELDS = ("brain_s_per_scan_median", "brain_s_per_scan_max", "wall_s", "real_time_factor",
                 "brain_real_time_factor")

#: One thread per worker process for numba's parallel layer and BLAS.
WORKER_ENV = {"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}

#: The ``LocalCluster``'s settings. One seed on a worker at a time (none queued behind it),
#: so a worker's death counts against the seed it was running only, and a second death fails
#: it. The worker's own threads wake seldom: no statistical profiler sampling the seed's
#: thread every 10 ms, the event loop's health check every 0.5 s (not 20 ms), memory and
#: system monitors every 1-2 s; on this machine that takes the worker's CPU beyond its seed
#: from about 8 % to about 1.5 %.
LOCAL_CLUSTER_CONFIG = {
    "distributed.scheduler.allowed-failures": 1,
    "distributed.scheduler.worker-saturation": 1.0,
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "500ms",
    "distributed.worker.memory.monitor-interval": "1s",
    "distributed.admin.system-monitor.interval": "2s",
    "distributed.admin.system-monitor.gil.enabled": False,
}

CRASH_ENV = "SWARM_GCS_TEST_CRASH"
CRASH_EXIT = 86
CLUSTER_EXTRA = "the cluster extra is not installed: pip install 'swarm-gcs[cluster]' (or '.[cluster]' in a checkout)"


@dataclass(frozen=True)
class SeedTask:
    """One run of a job.

    Parameters
    ----------
    key : str
        Unique within the job, e.g. ``seed-0007`` or ``cell-002/seed-0007``.
    scenario_text : str
        The scenario file's text (shipped, so a worker needs no shared file system).
    seed : int
    brain_config : gcs.brain.BrainConfig, optional
    duration_s : float, optional
    truth_planning : bool
        Also fly the seed planned on truth (``truth_metrics`` in the result).
    local_numba_cache : bool
        A worker without ``NUMBA_CACHE_DIR`` caches compiled kernels in its temporary directory.
    """

    key: str
    scenario_text: str
    seed: int
    brain_config: object = None
    duration_s: float | None = None
    truth_planning: bool = False
    local_numba_cache: bool = False


def comparable(metrics: dict) -> dict:
    """The metrics less :data:`TIMING_FIELDS`: equal for two runs of the same seed."""
    return {k: v for k, v in metrics.items() if k not in TIMING_FIELDS}


def default_workers() -> int:
    """The cores this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:   # not Linux
        return max(1, os.cpu_count() or 1)


# -- in the worker ----------------------------------------------------------------------

_prepared = threading.Lock()
_warm = False
_scenario_files: dict[str, str] = {}
_scenario_dir: tempfile.TemporaryDirectory | None = None


def prepare_worker(*, local_numba_cache: bool = False) -> dict:
    """Once per process: thread settings, the numba cache's place, the kernels loaded.

    Returns what the worker runs with (host, pid, numba threads, cache dir, seconds the
    kernels took to load or compile).
    """
    global _warm
    import multiprocessing

    with _prepared:
        if multiprocessing.parent_process() is not None:   # a worker process, not the command's own
            for k, v in WORKER_ENV.items():
                os.environ.setdefault(k, v)
        if local_numba_cache and not os.environ.get("NUMBA_CACHE_DIR"):
            os.environ["NUMBA_CACHE_DIR"] = os.path.join(tempfile.gettempdir(), f"swarm-gcs-numba-{os.getuid()}")
            if "numba" in sys.modules:   # read at import: read again before any kernel is defined
                from numba.core.config import reload_config

                reload_config()
        t0 = time.perf_counter()
        if not _warm:
            from planner import warmup as planner_warmup
            from tracker import warmup as tracker_warmup

            planner_warmup.warm_up()
            tracker_warmup.warm_up()
            _warm = True
        import numba

        return {"host": socket.gethostname(), "pid": os.getpid(), "numba_threads": numba.config.NUMBA_NUM_THREADS,
                "numba_cache_dir": os.environ.get("NUMBA_CACHE_DIR") or "beside the modules",
                "omp_threads": os.environ.get("OMP_NUM_THREADS"), "warm_up_s": round(time.perf_counter() - t0, 3)}


def _warm_dask_worker(local_numba_cache: bool = False) -> dict:
    return prepare_worker(local_numba_cache=local_numba_cache)


def _scenario_file(text: str) -> str:
    """A file holding ``text`` in this process's temporary directory (one per text)."""
    global _scenario_dir
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    path = _scenario_files.get(digest)
    if path is None:
        if _scenario_dir is None:
            _scenario_dir = tempfile.TemporaryDirectory(prefix="swarm-gcs-scenarios-")
        path = os.path.join(_scenario_dir.name, f"{digest}.toml")
        with open(path, "w") as f:
            f.write(text)
        _scenario_files[digest] = path
    return path


def _crash_hook(seed: int) -> None:
    """The test hook (module docstring): never in the main process."""
    spec = os.environ.get(CRASH_ENV)
    if not spec:
        return
    import multiprocessing

    if multiprocessing.parent_process() is None:
        return
    seeds, folder = spec.rsplit(":", 1)
    times = dict(item.split(":") for item in seeds.split(","))
    if str(seed) not in times:
        return
    done = [n for n in os.listdir(folder) if n.startswith(f"crash-{seed}-")]
    if len(done) < int(times[str(seed)]):
        open(os.path.join(folder, f"crash-{seed}-{len(done) + 1}"), "w").close()
        killer = threading.Timer(0.3, os._exit, (CRASH_EXIT,))    # mid-seed
        killer.daemon = True
        killer.start()


def _metrics(run) -> dict:
    return {k: v for k, v in run.metrics.items() if k != "ospa_series"}


def run_seed_task(task: SeedTask) -> dict:
    """Fly one task (no history); the result crosses back to the caller.

    Returns
    -------
    dict
        ``key``, ``seed``, ``status`` ("ok"), ``metrics``, ``truth_metrics`` (with
        truth planning), ``host``, ``pid`` and ``worker`` (its thread and cache settings).
    """
    worker = prepare_worker(local_numba_cache=task.local_numba_cache)
    _crash_hook(task.seed)
    from .offline import run_offline

    path = _scenario_file(task.scenario_text)
    out = {"key": task.key, "seed": task.seed, "status": "ok"}
    out["metrics"] = _metrics(run_offline(path, seed=task.seed, brain_config=task.brain_config,
                                          duration_s=task.duration_s, keep_history=False))
    if task.truth_planning:
        out["truth_metrics"] = _metrics(run_offline(path, seed=task.seed, brain_config=task.brain_config,
                                                    duration_s=task.duration_s, truth_planning=True,
                                                    keep_history=False))
    out["host"], out["pid"] = worker["host"], worker["pid"]
    out["worker"] = {k: worker[k] for k in ("numba_threads", "omp_threads", "numba_cache_dir")}
    return out


def failed_result(task: SeedTask, error: str, *, attempts: int | None) -> dict:
    return {"key": task.key, "seed": task.seed, "status": "failed", "error": error, "attempts": attempts}


def _error_text(exc: BaseException) -> str:
    return "".join(traceback.format_exception_only(type(exc), exc)).strip()


@contextmanager
def worker_environment(also=()):
    """:data:`WORKER_ENV` in ``os.environ`` (what spawned workers inherit); those keys, and
    the names in ``also`` (what Dask's nanny puts there), as they were afterwards.

    A value already set by the user is kept."""
    keys = set(WORKER_ENV) | set(also)
    saved = {k: os.environ.get(k) for k in keys}
    for k, v in WORKER_ENV.items():
        os.environ.setdefault(k, v)
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _terminate(executor) -> None:
    """End an executor's processes now (a stopped job: their seeds are not waited for)."""
    for p in list((getattr(executor, "_processes", None) or {}).values()):
        try:
            p.terminate()
        except (OSError, ValueError, AttributeError):
            pass


# -- backends ---------------------------------------------------------------------------

class SerialBackend:
    """One task after another in this process."""

    name = "1 process"
    workers = 1

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return None

    def cancel(self) -> None:
        self._stop = True

    def run(self, tasks, on_result) -> None:
        self._stop = False
        for task in tasks:
            if self._stop:
                return
            for attempt in (1, 2):
                try:
                    rec = run_seed_task(task)
                except Exception as exc:   # noqa: BLE001 - recorded with the seed
                    if attempt == 2:
                        on_result(failed_result(task, _error_text(exc), attempts=2))
                else:
                    rec["attempts"] = attempt
                    on_result(rec)
                    break


@dataclass
class _Flight:
    task: SeedTask
    executor: object
    alone: bool


class LocalPool:
    """``workers`` spawned processes on this machine (see the module docstring for failures)."""

    def __init__(self, workers: int) -> None:
        self.workers = int(workers)
        self.name = f"{self.workers} local processes"
        self._stop = threading.Event()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return None

    def cancel(self) -> None:
        self._stop.set()

    @staticmethod
    def _pool(n: int):
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        return ProcessPoolExecutor(n, mp_context=multiprocessing.get_context("spawn"), initializer=prepare_worker)

    def run(self, tasks, on_result) -> None:
        from concurrent.futures import FIRST_COMPLETED, wait
        from concurrent.futures.process import BrokenProcessPool

        queue, suspects = deque(tasks), deque()
        if not queue:
            return
        k = min(self.workers, len(queue))
        attempts: dict[str, int] = {}
        flights: dict[object, _Flight] = {}
        with worker_environment():
            shared = self._pool(k)
            try:
                while (queue or suspects or flights) and not self._stop.is_set():
                    while len(flights) < k and (queue or suspects):
                        alone = bool(suspects)
                        task = suspects.popleft() if alone else queue.popleft()
                        ex = self._pool(1) if alone else shared
                        attempts[task.key] = attempts.get(task.key, 0) + 1
                        flights[ex.submit(run_seed_task, task)] = _Flight(task, ex, alone)
                    done, _ = wait(list(flights), timeout=0.5, return_when=FIRST_COMPLETED)
                    for fut in done:
                        f = flights.pop(fut)
                        n = attempts[f.task.key]
                        try:
                            rec = fut.result()
                        except KeyboardInterrupt:       # Ctrl-C reached the workers too: stopping
                            self._stop.set()
                            continue
                        except BrokenProcessPool:
                            if f.executor is shared:         # replaced once; its other seeds follow here
                                shared.shutdown(wait=False, cancel_futures=True)
                                shared = self._pool(k)
                            if n >= 2:
                                on_result(failed_result(f.task, "its worker process died (twice)", attempts=n))
                            else:
                                suspects.append(f.task)
                        except Exception as exc:   # noqa: BLE001 - the task raised
                            if n >= 2:
                                on_result(failed_result(f.task, _error_text(exc), attempts=n))
                            else:
                                queue.appendleft(f.task)
                        else:
                            rec["attempts"] = n
                            on_result(rec)
                        finally:
                            if f.alone:
                                f.executor.shutdown(wait=False)
            finally:
                stopped = self._stop.is_set() or bool(flights)
                for f in flights.values():
                    if stopped:
                        _terminate(f.executor)
                    if f.alone:
                        f.executor.shutdown(wait=False, cancel_futures=True)
                if stopped:
                    _terminate(shared)
                shared.shutdown(wait=not stopped, cancel_futures=True)


class DaskBackend:
    """A Dask ``distributed`` cluster: ``address`` of its scheduler, or ``"local"`` for a
    ``LocalCluster`` of ``local_workers`` single-threaded processes on 127.0.0.1."""

    def __init__(self, address: str, *, local_workers: int = 2) -> None:
        try:
            import distributed  # noqa: F401
        except ImportError:
            raise RuntimeError(CLUSTER_EXTRA) from None
        self.address = address
        self.local_workers = local_workers
        self.local = address == "local"
        self.name = f"Dask LocalCluster of {local_workers}" if self.local else f"Dask scheduler {address}"
        self.cluster = self.client = None
        self.workers_info: dict = {}
        self.allowed_failures = None
        self._futures = []

    def __enter__(self):
        import dask
        from distributed import Client, LocalCluster

        pre_spawn = dask.config.get("distributed.nanny.pre-spawn-environ", default={}) or {}
        self._env = worker_environment(also=[*pre_spawn, "PYTHONHASHSEED"])
        self._env.__enter__()
        try:
            if self.local:
                with dask.config.set(LOCAL_CLUSTER_CONFIG):
                    self.cluster = LocalCluster(n_workers=self.local_workers, processes=True, threads_per_worker=1,
                                                host="127.0.0.1", dashboard_address=None)
                self.client = Client(self.cluster)
            else:
                try:
                    self.client = Client(self.address, timeout="20s")
                except OSError as exc:   # refused, timed out, a bad address
                    raise RuntimeError(f"cannot reach the Dask scheduler at {self.address}: {exc}") from None
            self.allowed_failures = self.client.run_on_scheduler(_allowed_failures)
            self.workers_info = self.client.run(_warm_dask_worker, not self.local)
        except BaseException:
            self.__exit__(*sys.exc_info())
            raise
        return self

    def __exit__(self, *exc):
        try:
            if self.client is not None:
                self.client.close()
            if self.cluster is not None:
                self.cluster.close()
        finally:
            self._env.__exit__(None, None, None)
        return None

    @property
    def workers(self) -> int:
        return max(1, len(self.workers_info))

    def cancel(self) -> None:
        if self.client is not None and self._futures:
            self.client.cancel(self._futures)

    def run(self, tasks, on_result) -> None:
        from distributed import as_completed

        tasks = list(tasks)
        if not tasks:
            return
        token = hashlib.sha256(f"{time.time()}{os.getpid()}".encode()).hexdigest()[:8]
        by_key = {}
        for t in tasks:
            fut = self.client.submit(run_seed_task, t, key=f"swarm-gcs-{token}-{t.key}", retries=1, pure=False)
            by_key[fut.key] = t
            self._futures.append(fut)
        # Results are gathered as each finishes (with_results) and the future released at
        # once: a result left in a worker's memory would be computed again if that worker died.
        for fut, value in as_completed(self._futures, with_results=True, raise_errors=False):
            task = by_key[fut.key]
            if fut.status == "finished":
                value.setdefault("attempts", None)
                on_result(value)
            elif fut.status != "cancelled":
                exc = value[1] if isinstance(value, tuple) and len(value) == 3 else fut.exception()
                text = _error_text(exc) if exc is not None else f"lost ({fut.status})"
                if type(exc).__name__ == "KilledWorker":
                    text = f"its worker process died ({self.allowed_failures + 1} times): {text}"
                on_result(failed_result(task, text, attempts=None))
            fut.release()
        self._futures = []


def _allowed_failures(dask_scheduler=None) -> int:
    return int(dask_scheduler.allowed_failures)


def make_backend(*, workers: int | None = None, scheduler: str | None = None, n_tasks: int | None = None):
    """The backend of the command-line options: Dask with ``scheduler``, else a local pool
    of ``workers`` processes (default: one per core; no more than ``n_tasks``), or this
    process for one worker (or nothing to run)."""
    if n_tasks == 0:
        return SerialBackend()
    if scheduler:
        return DaskBackend(scheduler)
    k = default_workers() if workers is None else int(workers)
    if k <= 1:
        return SerialBackend()
    return LocalPool(k if n_tasks is None else min(k, n_tasks))
