"""Chunked, resumable runs of independent work items: a process pool, a local Dask cluster or a Dask scheduler.

A study that evaluates many independent items (the Monte Carlo's beams, the sweep's design points) hands this
module a *task* ``task(payload, items) -> list of records`` (a module-level function, so that it pickles), the
shared *payload* (everything every item needs: the case, the options, the nominal controllers) and the items cut
into *chunks*.  What is sent where:

* the payload once per worker, not once per task: the pool's worker initializer receives it (inherited under
  ``fork``), Dask's ``Client.scatter(..., broadcast=True)`` places it on every worker and the tasks refer to it;
* one task per chunk (many items each), so the per-task overhead (pickling, scheduling: milliseconds on Dask,
  tools/bench_sweep.py) is paid per chunk; at most ``2 x workers`` chunks are in flight, so the driver never holds
  more than that many results and the submission queue never grows with the run;
* BLAS pinned to one thread inside every task (:func:`smartbeam.blas.single_thread`), on any worker, so that J
  workers use J cores and a remote worker needs no setting of its own;
* each finished chunk's records written at once to a file of their own (:class:`ChunkStore`, one JSON line per
  record, written atomically), so a run killed at any point (``kill -9`` included) keeps every finished chunk,
  and a rerun with the same fingerprint evaluates only the missing ones.

Records are placed by chunk and item index, never by completion order, and every record goes through one JSON
round trip (the files' form) whichever way it came back, so the same inputs give the same records on the pool,
in this process, on a local cluster or on a remote one.

Schedulers (``--scheduler``): none (default) the process pool (``--jobs`` workers; 1: in this process);
``local`` / ``local:N`` a ``distributed.LocalCluster`` of N single-threaded worker processes (default: the cores);
anything else the address of a running ``dask scheduler`` (``tcp://host:8786``; its workers must import this
package: the same version on the same Python, and for the same last digits the same BLAS kernel: start them with
``OPENBLAS_CORETYPE=Haswell`` as the command line pins it for itself, smartbeam.blas; a local cluster's workers
inherit it).
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path

from ..blas import single_thread
from ..errors import OptionError
from ..fileio import atomic_write_bytes

MAX_IN_FLIGHT_PER_WORKER = 2


def default_jobs() -> int:
    """The cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


@dataclass(frozen=True)
class Scheduler:
    """Where the chunks run: ``kind`` "pool" (``workers`` processes; 1 is this process), "local" (a local Dask
    cluster of ``workers`` processes) or "dask" (the scheduler at ``address``)."""

    kind: str = "pool"
    workers: int = 1
    address: str | None = None

    def describe(self) -> str:
        if self.kind == "pool":
            return "this process" if self.workers == 1 else f"a pool of {self.workers} processes"
        if self.kind == "local":
            return f"a local Dask cluster of {self.workers} workers"
        return f"the Dask scheduler at {self.address}"


def parse_scheduler(text, jobs: int | None) -> Scheduler:
    """``--scheduler`` (None, ``local``, ``local:N``, an address) and ``--jobs`` as a :class:`Scheduler`."""
    if text is None or str(text).strip() == "":
        return Scheduler("pool", jobs or default_jobs())
    t = str(text).strip()
    if t == "local" or t.startswith("local:"):
        n = t.partition(":")[2]
        if n == "":
            return Scheduler("local", jobs or default_jobs())
        if not n.isdigit() or not 1 <= int(n) <= 256:
            raise OptionError("--scheduler", t, "local:N needs a number of workers N in [1, 256]")
        return Scheduler("local", int(n))
    if any(c.isspace() for c in t) or ":" not in t:
        raise OptionError("--scheduler", t, "must be local, local:N or a Dask scheduler address host:port "
                          "(tcp://host:8786)")
    return Scheduler("dask", 0, t if "://" in t else f"tcp://{t}")


def plan_chunks(items: list, size: int) -> list:
    """``items`` cut into consecutive chunks of ``size`` (the last one shorter)."""
    if size < 1:
        raise OptionError("--chunk", size, "must be an integer >= 1")
    return [list(items[i:i + size]) for i in range(0, len(items), size)]


def fingerprint(settings: dict) -> str:
    """A short hash of a run's defining settings (JSON, sorted keys): a resumed run must match it."""
    return hashlib.sha256(json.dumps(settings, sort_keys=True, default=str).encode()).hexdigest()[:16]


def _roundtrip(records: list) -> list:
    return [json.loads(json.dumps(r, allow_nan=False)) for r in records]


class ChunkStore:
    """A folder of one file per finished chunk (``chunk-000012.jsonl``: a JSON line per record) and a
    ``manifest.json`` with the run's fingerprint and chunk count.  A folder with another fingerprint (another
    seed, count, case or chunk size) is cleared first: its chunks belong to another run."""

    def __init__(self, folder, fp: str, n_chunks: int):
        self.folder = Path(folder)
        self.n_chunks = n_chunks
        manifest = {"fingerprint": fp, "chunks": n_chunks}
        path = self.folder / "manifest.json"
        old = None
        if path.is_file():
            try:
                old = json.loads(path.read_text())
            except (OSError, ValueError):
                old = None
        self.resumed = old == manifest
        if not self.resumed:
            for f in self.folder.glob("chunk-*.jsonl"):
                f.unlink()
            atomic_write_bytes(path, (json.dumps(manifest) + "\n").encode())

    def path(self, k: int) -> Path:
        return self.folder / f"chunk-{k:06d}.jsonl"

    def done(self) -> set:
        return {k for k in range(self.n_chunks) if self.path(k).is_file()}

    def write(self, k: int, records: list) -> None:
        atomic_write_bytes(self.path(k), "".join(json.dumps(r, allow_nan=False) + "\n" for r in records).encode())

    def read(self, k: int) -> list:
        with open(self.path(k), encoding="utf-8") as fh:
            return [json.loads(line) for line in fh if line.strip()]

    def remove(self) -> None:
        """Delete the chunks and the manifest (after the combined results are written)."""
        for f in self.folder.glob("chunk-*.jsonl"):
            f.unlink()
        (self.folder / "manifest.json").unlink(missing_ok=True)
        try:
            self.folder.rmdir()
        except OSError:
            pass


def remove_chunks(folder) -> None:
    """Delete a finished run's chunk folder (its chunk files and manifest only)."""
    folder = Path(folder)
    if folder.is_dir():
        for f in [*folder.glob("chunk-*.jsonl"), folder / "manifest.json"]:
            f.unlink(missing_ok=True)
        try:
            folder.rmdir()
        except OSError:
            pass


class Records:
    """The records of a run in item order, from memory or read back chunk by chunk from a :class:`ChunkStore`
    (so that a large run's records are never all in the driver's memory at once).  ``skip`` leading records
    are left out (a study's reference record)."""

    def __init__(self, chunks: list | None = None, store: ChunkStore | None = None, sizes: list | None = None,
                 skip: int = 0):
        self._chunks, self._store, self._skip = chunks, store, skip
        self._sizes = [len(c) for c in chunks] if chunks is not None else list(sizes or [])

    def __len__(self) -> int:
        return sum(self._sizes) - self._skip

    def _chunk(self, k):
        return self._chunks[k] if self._chunks is not None else self._store.read(k)

    def __iter__(self):
        skip = self._skip
        for k in range(len(self._sizes)):
            recs = self._chunk(k)
            if skip:
                n = min(skip, len(recs))
                recs, skip = recs[n:], skip - n
            yield from recs

    def __getitem__(self, i: int):
        if not -len(self) <= i < len(self):
            raise IndexError(i)
        j = (i % len(self)) + self._skip
        for k, n in enumerate(self._sizes):
            if j < n:
                return self._chunk(k)[j]
            j -= n
        raise IndexError(i)

    def remove_store(self) -> None:
        """Delete the chunk files behind these records (once the combined results are written)."""
        if self._store is not None:
            self._store.remove()

    def head(self) -> list:
        """The skipped leading records."""
        out: list = []
        k = 0
        while len(out) < self._skip:
            out += self._chunk(k)[: self._skip - len(out)]
            k += 1
        return out


# The payload of the pool's workers: set once per worker process by its initializer (the pool's way of sending
# it once), read by every chunk that worker runs.  Process-local, never set in the driver.
_WORKER_PAYLOAD: dict = {}


def _pool_init(payload) -> None:
    _WORKER_PAYLOAD["payload"] = payload


def _pool_chunk(task, items):
    with single_thread():
        return task(_WORKER_PAYLOAD["payload"], items)


def run_chunk(task, payload, items):
    """One chunk on any worker: ``task(payload, items)`` with BLAS on one thread."""
    with single_thread():
        return task(payload, items)


def _mp_context():
    import multiprocessing as mp

    # fork where the platform has it: the workers inherit the imported modules (about 1 s of imports each)
    return mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")


def _run_bounded(submit, todo, limit, wait_any):
    """Submit chunks of ``todo`` (k, items) keeping at most ``limit`` in flight; yield (k, records) as they
    finish.  ``submit(k, items)`` returns a future, ``wait_any(futs)`` the finished ones."""
    todo = list(todo)
    pending = {}
    pos = 0
    while pos < len(todo) or pending:
        while pos < len(todo) and len(pending) < limit:
            k, items = todo[pos]
            pending[submit(k, items)] = k
            pos += 1
        for fut in wait_any(list(pending)):
            k = pending.pop(fut)
            yield k, fut.result()


def execute(task, payload, chunks: list, scheduler: Scheduler, store: ChunkStore | None = None,
            progress=None, executor=None) -> list | None:
    """Run ``task`` on every chunk not yet in ``store`` (module docstring).  Without a store: the records per
    chunk (a list in chunk order); with one: None (the records are in the store's files).  ``executor``: any
    ``concurrent.futures`` executor instead of the scheduler (the payload then goes with every chunk)."""
    done = store.done() if store is not None else set()
    todo = [(k, c) for k, c in enumerate(chunks) if k not in done]
    results: list | None = None if store is not None else [None] * len(chunks)

    def keep(k, recs):
        recs = _roundtrip(recs)
        if store is not None:
            store.write(k, recs)
        else:
            results[k] = recs
        if progress is not None:
            progress.update(len(chunks[k]))

    if executor is not None:
        from concurrent.futures import FIRST_COMPLETED, wait

        for k, recs in _run_bounded(lambda k, c: executor.submit(run_chunk, task, payload, c), todo,
                                    MAX_IN_FLIGHT_PER_WORKER * 4,
                                    lambda fs: wait(fs, return_when=FIRST_COMPLETED).done):
            keep(k, recs)
    elif scheduler.kind == "pool" and scheduler.workers == 1:
        for k, c in todo:
            keep(k, run_chunk(task, payload, c))
    elif scheduler.kind == "pool":
        from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

        with ProcessPoolExecutor(max_workers=scheduler.workers, mp_context=_mp_context(), initializer=_pool_init,
                                 initargs=(payload,)) as ex:
            try:
                for k, recs in _run_bounded(lambda k, c: ex.submit(_pool_chunk, task, c), todo,
                                            MAX_IN_FLIGHT_PER_WORKER * scheduler.workers,
                                            lambda fs: wait(fs, return_when=FIRST_COMPLETED).done):
                    keep(k, recs)
            except BaseException:
                ex.shutdown(wait=True, cancel_futures=True)
                raise
    else:
        _execute_dask(task, payload, todo, scheduler, keep)
    if progress is not None:
        progress.close()
    return results


def _execute_dask(task, payload, todo, scheduler: Scheduler, keep) -> None:
    try:
        import dask
        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise OptionError("--scheduler", scheduler.address or "local", "needs dask.distributed: pip install "
                          "'smartbeam[dask]'") from None
    import logging
    import uuid

    cluster = None
    if scheduler.kind == "local":
        # single-threaded worker processes: one BLAS thread each (run_chunk pins it) on one core each
        # the workers' statistical profiler off: it samples the task's stack every 10 ms, which cost ~15 % of a
        # beam's CPU here (tools/bench_sweep.py); nobody reads its profiles in a batch run
        with dask.config.set({"distributed.worker.profile.enabled": False}):
            cluster = LocalCluster(n_workers=scheduler.workers, threads_per_worker=1, processes=True,
                                   dashboard_address=":0", silence_logs=logging.ERROR)
        client = Client(cluster)
    else:
        try:
            client = Client(scheduler.address, timeout=30)
        except (OSError, TimeoutError) as exc:
            raise OptionError("--scheduler", scheduler.address, f"no Dask scheduler answers there ({exc})") from None
    try:
        workers = max(1, len(client.scheduler_info().get("workers", {})))
        shared = client.scatter(payload, broadcast=True, hash=False)    # sent once, to every worker
        run = uuid.uuid4().hex[:8]
        todo = list(todo)
        limit = MAX_IN_FLIGHT_PER_WORKER * workers
        pos = 0
        futs = {}

        def submit():
            nonlocal pos
            k, items = todo[pos]
            pos += 1
            f = client.submit(run_chunk, task, shared, items, key=f"smartbeam-chunk-{run}-{k}", pure=False)
            futs[f.key] = k
            return f

        ac = as_completed([submit() for _ in range(min(limit, len(todo)))])
        for fut in ac:
            k = futs.pop(fut.key)
            keep(k, fut.result())
            fut.release()
            if pos < len(todo):
                ac.add(submit())
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


