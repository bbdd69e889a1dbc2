"""smartbeam.studies.executor: chunks on the pool, on a local Dask cluster and on separate dask scheduler / worker
processes give the same records as one process; completion order changes nothing; a run killed with SIGKILL
resumes from its finished chunks.  Small runs (a few beams) and every subprocess bounded in time."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from smartbeam.studies import executor as E
from smartbeam.studies import robustness as R

PYTHON = sys.executable
SRC = str(Path(__file__).resolve().parents[1] / "python")


def _env():
    env = dict(os.environ)
    env["PYTHONPATH"] = SRC + os.pathsep + env.get("PYTHONPATH", "")
    env.setdefault("OPENBLAS_CORETYPE", "Haswell")
    for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        env[k] = "1"
    return env


@pytest.fixture(scope="module")
def nominal():
    from smartbeam.blas import single_thread

    with single_thread():
        return R.nominal_set()


@pytest.fixture(scope="module")
def serial(nominal):
    return R.run(samples=3, seed=7, jobs=1, nominal=nominal, chunk=2)


def _recs(res):
    return json.dumps(list(res.samples), sort_keys=True)


def _slow_reverse(payload, items):
    """A stand-in task whose later chunks finish first (the pool places them by index anyway)."""
    time.sleep(0.05 * (payload - items[0]))
    return [{"i": i, "x": i * 0.1} for i in items]


def test_placement_is_by_index_not_by_completion():
    chunks = E.plan_chunks(list(range(8)), 1)
    got = E.execute(_slow_reverse, 8, chunks, E.Scheduler("pool", 2))
    assert [r["i"] for c in got for r in c] == list(range(8))
    assert got == E.execute(_slow_reverse, 8, chunks, E.Scheduler("pool", 1))


def test_scheduler_parsing():
    assert E.parse_scheduler(None, 3) == E.Scheduler("pool", 3)
    assert E.parse_scheduler("local", 2) == E.Scheduler("local", 2)
    assert E.parse_scheduler("local:4", None) == E.Scheduler("local", 4)
    assert E.parse_scheduler("127.0.0.1:8786", None).address == "tcp://127.0.0.1:8786"
    for bad in ("local:0", "local:x", "nohost"):
        with pytest.raises(ValueError, match="--scheduler"):
            E.parse_scheduler(bad, None)


def test_local_dask_cluster_gives_the_pool_s_records(nominal, serial):
    pytest.importorskip("distributed")
    res = R.run(samples=3, seed=7, jobs=2, nominal=nominal, chunk=2, scheduler=E.Scheduler("local", 2))
    assert _recs(res) == _recs(serial) and res.summary == serial.summary
    pooled = R.run(samples=3, seed=7, jobs=2, nominal=nominal, chunk=1)
    assert _recs(pooled) == _recs(serial)


def _wait_for(path: Path, timeout: float):
    t0 = time.monotonic()
    while not path.exists():
        if time.monotonic() - t0 > timeout:
            raise TimeoutError(f"{path} did not appear in {timeout:g} s")
        time.sleep(0.2)


def test_separate_scheduler_and_worker_processes_give_the_same_records(nominal, serial, tmp_path):
    """A `dask scheduler` and a `dask worker` (two worker processes, one thread each) on the loopback address,
    started and stopped here (at most 90 s to come up)."""
    pytest.importorskip("distributed")
    dask = Path(PYTHON).with_name("dask")
    if not dask.exists():
        pytest.skip("the dask command is not installed beside this Python")
    sfile = tmp_path / "scheduler.json"
    procs = []
    try:
        procs.append(subprocess.Popen([str(dask), "scheduler", "--host", "127.0.0.1", "--port", "0",
                                       "--no-dashboard", "--scheduler-file", str(sfile)], env=_env(),
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        _wait_for(sfile, 90)
        address = json.loads(sfile.read_text())["address"]
        procs.append(subprocess.Popen([str(dask), "worker", address, "--nworkers", "2", "--nthreads", "1",
                                       "--no-dashboard"], env=_env(), stdout=subprocess.DEVNULL,
                                      stderr=subprocess.DEVNULL))
        from distributed import Client

        with Client(address, timeout=30) as c:
            c.wait_for_workers(2, timeout=90)
        res = R.run(samples=3, seed=7, jobs=2, nominal=nominal, chunk=1, scheduler=E.parse_scheduler(address, 2))
        assert _recs(res) == _recs(serial) and res.summary == serial.summary
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in reversed(procs):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=10)


def test_killed_run_resumes_without_recomputing_finished_chunks(nominal, tmp_path):
    """`smartbeam robustness` killed with SIGKILL after two finished chunks: the same run again computes only the
    chunks that were missing, and its records are those of an uninterrupted run."""
    out = tmp_path / "rob"
    chunks = out / R.CHUNKS_DIR
    cmd = [PYTHON, "-m", "smartbeam.cli", "robustness", "--samples", "5", "--seed", "3", "--chunk", "1",
           "--jobs", "1", "--out", str(out)]
    p = subprocess.Popen(cmd, env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        t0 = time.monotonic()
        while len(list(chunks.glob("chunk-*.jsonl"))) < 2:
            assert p.poll() is None, "the run ended before it could be killed"
            assert time.monotonic() - t0 < 240, "no two chunks in 240 s"
            time.sleep(0.1)
        os.kill(p.pid, signal.SIGKILL)
    finally:
        p.wait(timeout=30)
    # (inode, mtime) of each finished chunk: an atomic rewrite would make a new inode
    done_before = {f.name: (f.stat().st_ino, f.stat().st_mtime_ns) for f in chunks.glob("chunk-*.jsonl")}
    assert 2 <= len(done_before) < 6 and not (out / "robustness.json").exists()
    res = R.run(samples=5, seed=3, jobs=1, nominal=nominal, chunk=1, workdir=chunks)
    assert res.chunks["resumed"] == len(done_before)
    assert res.chunks["computed"] == 6 - len(done_before)
    for name, ident in done_before.items():                # the finished chunks were read, not rewritten
        st = (chunks / name).stat()
        assert (st.st_ino, st.st_mtime_ns) == ident
    whole = R.run(samples=5, seed=3, jobs=1, nominal=nominal, chunk=5)
    assert _recs(res) == _recs(whole) and res.summary == whole.summary
