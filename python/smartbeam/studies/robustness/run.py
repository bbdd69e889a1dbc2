"""The Monte Carlo run: the nominal design once, the beams in chunks on the executor, the summary."""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

from ..._version import __version__
from ...blas import single_thread
from ...progress import ProgressBar
from ..executor import ChunkStore, Records, Scheduler, execute, fingerprint, plan_chunks
from .beam import Payload, close_loops, evaluate_chunk, nominal_set
from .scatter import Scatter, mc_elements
from .settings import (DEFAULT_CHUNK, DEFAULT_SAMPLES, DEFAULT_SEED, GATE_ALPHA, GATE_DELAY_SAMPLES,
                       check_arguments, int_arg)
from .statistics import summarise


@dataclass(frozen=True)
class RunResult:
    settings: dict
    nominal: dict           # "design_mesh": the nominal beam's verdicts as codegen sees them; "run_mesh"
    samples: Records        # per-sample records, by index (a sequence; on disk for a run with a work folder)
    summary: dict           # id -> statistics
    elapsed_s: float
    jobs: int
    chunks: dict            # {"total", "resumed", "computed", "size"}: what this call evaluated


def run(case=None, samples: int = DEFAULT_SAMPLES, seed: int = DEFAULT_SEED, jobs: int | None = None,
        scatter: Scatter = Scatter(), progress=None, nominal=None, executor=None,
        scheduler: Scheduler | None = None, chunk: int = DEFAULT_CHUNK, workdir=None, bar_stream=None) -> RunResult:
    """The Monte Carlo run: ``samples`` perturbed beams of ``case`` (a Case, a path or None for the built-in one).

    ``nominal`` = (bm, DiscreteSet) skips the nominal design (tests reuse it).  Where the beams run
    (smartbeam.studies.executor): ``scheduler`` (default: a pool of ``jobs`` processes), or any
    ``concurrent.futures`` ``executor``; ``chunk`` beams per task.  ``workdir``: a folder for the finished chunks
    (one file each): a run killed and started again with the same settings evaluates only the missing chunks,
    and the records are read back from there rather than kept in memory.  ``progress(msg)``: stage messages;
    ``bar_stream``: where the progress bar goes (None: no bar).  The records do not depend on any of these."""
    samples, seed, jobs = check_arguments(samples, seed, jobs)
    chunk = int_arg("--chunk", chunk, 1)
    scheduler = scheduler or Scheduler("pool", jobs)
    workers = scheduler.workers or jobs
    scatter = scatter.validate()
    t0 = time.perf_counter()
    with single_thread():
        bm, dset = nominal if nominal is not None else nominal_set(case)
    if progress:
        progress(f"nominal design: {len(dset.controllers)} controllers at {dset.options.rate_hz:g} Hz, truth plant "
                 f"{dset.truth.n_modes} modes up to {dset.options.truth_cutoff_hz:g} Hz")
    n_el = mc_elements(bm.case, scatter)   # a bad position tolerance is refused before any work
    payload = Payload(case=bm.case, scatter=scatter, seed=seed, opts=dset.options, controllers=dset.controllers)
    chunks = plan_chunks([-1, *range(samples)], chunk)     # -1: the nominal beam on the run's mesh
    store = None
    if workdir is not None:
        fp = fingerprint({"study": "robustness", "version": __version__, "case": repr(bm.case), "seed": seed,
                          "samples": samples, "scatter": asdict(scatter), "options": dset.options.as_dict(),
                          "chunk": chunk})
        store = ChunkStore(workdir, fp, len(chunks))
    done = store.done() if store is not None else set()
    if progress:
        progress(f"{samples} beams on {scheduler.describe() if executor is None else 'the given executor'}, "
                 f"{n_el}-element mesh, {len(chunks)} chunks of {chunk}"
                 + (f", {len(done)} already done (resumed)" if done else ""))
    bar = ProgressBar(samples + 1, label="beams", stream=bar_stream, start=sum(len(chunks[k]) for k in done))
    per_chunk = execute(evaluate_chunk, payload, chunks, scheduler, store, bar, executor)
    recs = (Records(chunks=per_chunk, skip=1) if store is None else
            Records(store=store, sizes=[len(c) for c in chunks], skip=1))
    ref = recs.head()[0]
    with single_thread():
        # the nominal truth plant codegen's gate judged (rig designs: the full rig truth)
        design_mesh = close_loops(dset.gate_truth if dset.gate_truth is not None else dset.truth, dset.controllers)
    if dset.rig is not None:
        r = dset.rig.rig
        truth = (f"the rig truth plant: the FE modes up to {r.truth_modes_hz:g} Hz ({dset.rig.mm.n_modes} modes), "
                 f"statically corrected, with the rig's electronics (amplifier {r.amplifier_hz:g} Hz, DC block "
                 f"{r.highpass_hz:g} Hz, anti-alias {r.antialias_hz:g} Hz), the amplifier gain scattered")
    else:
        truth = f"the truth plant up to {dset.options.truth_cutoff_hz:g} Hz, statically corrected"
    settings = {"case": bm.case.name, "case_source": bm.case.source, "samples": samples, "seed": seed, "truth": truth,
                "scatter": asdict(scatter), "bounds": scatter.bounds(), "case_elements": bm.case.elements,
                "length_m": bm.case.length, "run_elements": n_el,
                "options": dset.options.as_dict(),
                "gate": {"disk_alpha": GATE_ALPHA, "delay_margin_samples": GATE_DELAY_SAMPLES},
                "margins": "disk and delay margins at the actuator input (smartbeam.analysis.margins.batch_margins)"}
    nominal_rec = {"design_mesh": design_mesh, "run_mesh": ref["loops"]}
    return RunResult(settings=settings, nominal=nominal_rec, samples=recs, summary=summarise(recs, dset.controllers),
                     elapsed_s=time.perf_counter() - t0, jobs=workers,
                     chunks={"total": len(chunks), "resumed": len(done), "computed": len(chunks) - len(done),
                             "size": chunk})
