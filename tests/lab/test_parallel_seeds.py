"""Seeds in parallel (lab/pool.py): a pool of two local processes and a Dask LocalCluster of
two give every seed the metrics of one process (less the wall-clock fields); a worker that
dies under a seed has it retried once, and a seed whose worker dies twice is recorded as
failed while the others finish."""

import os
import sys
from pathlib import Path

import pytest

from lab.pool import TIMING_FIELDS, DaskBackend, LocalPool, SeedTask, SerialBackend, comparable

SEEDS = (11, 12, 13, 14)
DURATION_S = 20.0   # about a second of CPU per seed


@pytest.fixture(scope="module")
def scenario_text():
    # The suite's own conftest by its path: under xdist "conftest" may name another
    # folder's conftest module (tests/vehicle_sim has one too).
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location("tests_root_conftest", Path(__file__).parents[1] / "conftest.py")
    root = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(root)
    return root.small_scenario(agents=((100.0, 300.0), (100.0, 900.0)),
                          targets=((1800.0, 400.0, -3.0, 0.0), (1750.0, 850.0, 0.0, -2.0)))


def _tasks(text, seeds=SEEDS):
    return [SeedTask(key=f"seed-{s:04d}", scenario_text=text, seed=s, duration_s=DURATION_S) for s in seeds]


def _run(backend, tasks):
    out = {}
    with backend:
        backend.run(tasks, lambda rec: out.__setitem__(rec["seed"], rec))
    return out


@pytest.fixture(scope="module")
def one_process(scenario_text):
    return _run(SerialBackend(), _tasks(scenario_text))


def _assert_same(runs, reference):
    assert sorted(runs) == sorted(reference)
    for seed, rec in runs.items():
        assert rec["status"] == "ok", rec
        a, b = rec["metrics"], reference[seed]["metrics"]
        assert a["seed"] == seed
        # Only the wall-clock fields may differ, and every other one is equal.
        assert {k for k in a if a[k] != b[k]} <= set(TIMING_FIELDS), seed
        assert comparable(a) == comparable(b)


def test_two_local_processes_on_a_cold_numba_cache_give_the_metrics_of_one(scenario_text, one_process, tmp_path,
                                                                           monkeypatch):
    # Both workers start on one empty cache directory at once (a fresh machine, or a
    # cluster's local disk): each compiles the kernels, they write the same cache files side
    # by side, and the seeds' metrics are those of the warm process. (The other pool and
    # Dask tests run on the warm cache.)
    cache = tmp_path / "numba-cache"
    cache.mkdir()
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(cache))
    assert all(r["pid"] == os.getpid() for r in one_process.values())
    runs = _run(LocalPool(2), _tasks(scenario_text))
    _assert_same(runs, one_process)
    assert all(r["worker"]["numba_cache_dir"] == str(cache) for r in runs.values())
    # The kernels were compiled into it (an index and at least one object file each).
    assert len(list(cache.rglob("*.nbi"))) >= 5 and list(cache.rglob("*.nbc"))
    # Two workers were started; on a loaded machine the second may come up only after the
    # first has run every seed (seen in a suite run), so one pid or two.
    pids = {r["pid"] for r in runs.values()}
    assert os.getpid() not in pids and len(pids) in (1, 2)
    assert all(r["attempts"] == 1 for r in runs.values())
    # The workers ran with one numba thread and one BLAS thread each; this process's
    # environment is as it was.
    assert all(r["worker"]["numba_threads"] == 1 and r["worker"]["omp_threads"] == "1" for r in runs.values())
    assert os.environ.get("OMP_NUM_THREADS") == _OMP_BEFORE


_OMP_BEFORE = os.environ.get("OMP_NUM_THREADS")


def _crash(monkeypatch, tmp_path, spec):
    """The test hook of lab/pool.py: seed -> the attempts on which its worker dies."""
    folder = tmp_path / "crashes"
    folder.mkdir()
    monkeypatch.setenv("SWARM_GCS_TEST_CRASH", ",".join(f"{s}:{n}" for s, n in spec.items()) + f":{folder}")
    return lambda seed: len(list(folder.glob(f"crash-{seed}-*")))


def _check_crashes(runs, one_process, deaths):
    # Seed 12's worker died once: retried and done; seed 13's died twice: failed, with why;
    # every other seed (one was in flight beside a dying one) as in one process. A pool
    # cannot tell which of its workers died: when seed 13 was submitted beside seed 12's
    # first attempt (a loaded machine starts 12's worker late), 12's death breaks 13's
    # attempt before 13 reaches its own, and 13 is retried alone and dies there. That is
    # its second attempt and its first death of its own (seen once in a loaded suite run).
    assert deaths(12) == 1 and deaths(13) in (1, 2)
    assert runs[13]["status"] == "failed" and "worker process died" in runs[13]["error"], runs[13]
    _assert_same({s: r for s, r in runs.items() if s != 13}, {s: r for s, r in one_process.items() if s != 13})


@pytest.mark.slow
def test_a_dying_local_worker_has_its_seed_retried_once_then_recorded_failed(scenario_text, one_process,
                                                                             tmp_path, monkeypatch):
    deaths = _crash(monkeypatch, tmp_path, {12: 1, 13: 2})
    runs = _run(LocalPool(2), _tasks(scenario_text, SEEDS[:3]))
    assert runs[12]["attempts"] == 2 and runs[13]["attempts"] == 2
    _check_crashes(runs, {s: one_process[s] for s in SEEDS[:3]}, deaths)


@pytest.mark.slow
def test_a_dask_local_cluster_gives_the_metrics_of_one_process_and_retries_a_dead_worker_once(
        scenario_text, one_process, tmp_path, monkeypatch):
    deaths = _crash(monkeypatch, tmp_path, {12: 1, 13: 2})
    backend = DaskBackend("local", local_workers=2)
    runs = {}
    with backend:
        assert backend.cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        assert len({w["pid"] for w in backend.workers_info.values()}) == 2 != os.getpid()
        assert all(w["numba_threads"] == 1 and w["omp_threads"] == "1" for w in backend.workers_info.values())
        assert backend.allowed_failures == 1
        backend.run(_tasks(scenario_text), lambda rec: runs.__setitem__(rec["seed"], rec))
    assert backend.client.status == "closed" and backend.cluster.status.name == "closed"
    _check_crashes(runs, one_process, deaths)


def _tcp_port() -> int:
    import socket

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@pytest.mark.slow
def test_a_dask_scheduler_and_two_workers_started_apart_give_the_metrics_of_one_process(scenario_text, one_process,
                                                                                      tmp_path):
    # What a user runs on their machines: `dask scheduler`, then `dask worker ADDRESS` on
    # each, then --scheduler ADDRESS; here three processes on loopback, ended by the test.
    import subprocess

    from distributed import Client

    dask_cli = Path(sys.executable).with_name("dask")
    port = _tcp_port()
    address = f"tcp://127.0.0.1:{port}"
    log = open(tmp_path / "dask.log", "w")
    procs = [subprocess.Popen([str(dask_cli), "scheduler", "--host", "127.0.0.1", "--port", str(port),
                               "--no-dashboard"], stdout=log, stderr=subprocess.STDOUT)]
    try:
        procs += [subprocess.Popen([str(dask_cli), "worker", address, "--host", "127.0.0.1", "--nthreads", "1",
                                    "--no-dashboard", "--name", f"w{i}"], stdout=log, stderr=subprocess.STDOUT)
                  for i in range(2)]
        with Client(address, timeout="30s") as probe:
            probe.wait_for_workers(2, timeout=90)
        runs = _run(DaskBackend(address), _tasks(scenario_text, seeds=SEEDS[:3]))
        _assert_same(runs, {s: one_process[s] for s in SEEDS[:3]})
        # The seeds ran in the workers started above, not here, on one thread each.
        pids = {r["pid"] for r in runs.values()}
        assert os.getpid() not in pids and 1 <= len(pids) <= 2
        assert all(r["worker"]["numba_threads"] == 1 for r in runs.values())
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=10)
        log.close()


def test_without_the_cluster_extra_the_error_names_it(scenario_text, tmp_path, monkeypatch, capsys, write_scenario):
    from lab.cli import main

    monkeypatch.setitem(sys.modules, "distributed", None)     # import distributed -> ImportError
    with pytest.raises(RuntimeError, match=r"pip install 'swarm-gcs\[cluster\]'"):
        DaskBackend("local")
    path = tmp_path / "s.toml"
    path.write_text(scenario_text)
    rc = main(["offline", str(path), "--seeds", "3", "--scheduler", "local", "--duration", "5",
               "--out", str(tmp_path / "run")])
    assert rc == 2 and "the cluster extra is not installed" in capsys.readouterr().err
