"""``smartbeam robustness``: Monte Carlo over as-built beams, every default controller closed around each.

    smartbeam robustness [--case FILE] [--samples N] [--seed S] [--out DIR] [--jobs J]
                         [--scheduler local[:N] | ADDRESS] [--chunk N]

The controllers are designed once, on the *nominal* beam (``smartbeam.pipeline.discretise``, the defaults of
``smartbeam codegen``).  Each sample is a beam as it might come out of the workshop: the case with every layer's
modulus, density and thickness, each mode's damping ratio and each patch's position perturbed (:mod:`.scatter`),
validated like a case file (``Case.with_changes``), rebuilt from the FE model (``smartbeam.model.build``), its own
discrete truth plant at the codegen rate and cut-off (``smartbeam.discrete.plants.truth_plant``: statically
corrected for the modes above the cut-off), and every controller closed around that plant (:mod:`.beam`).  Per
controller the command reports (:mod:`.statistics`) the fraction of beams on which the loop is stable, the
distribution of the disk margin alpha (balanced skew, loop broken at the actuator input; an unstable loop counts
as 0; ``smartbeam.analysis.margins.batch_margins``) against the gate alpha = 0.3, the delay margin, and the
fraction of beams that would pass codegen's gate at their own residual damping (stable, alpha >= 0.3, delay >= 2
samples; the gate's sweep over residual damping is not repeated per beam: the damping scatter is that sweep
here).  CAVF's sign law is not linear: for it only the linear parts are checked (the controller's own recursion
and the open-loop plant, as codegen does), and it has no margins.  Unstable loops are listed with their worst
pole and the open-loop mode nearest to it.  Output (:mod:`.report`, :mod:`.output`): a table on the console;
robustness.md, robustness.json (every draw and every verdict) and robustness.png (fraction stable, the CDF of
alpha) in ``--out``, written as one set.

Seeds, chunks and where they run
    Sample i draws from its own seed (:mod:`.scatter`), so a sample is a function of (case, seed, i) alone and
    the run does not depend on ``--jobs``, ``--scheduler``, ``--chunk`` or the order the workers finish in.  The
    beams go in chunks of ``--chunk`` (default 20, about 2 CPU-s each) to the executor
    (:mod:`smartbeam.studies.executor`): a process pool by default, a local Dask cluster (``--scheduler local``)
    or a running Dask scheduler (``--scheduler tcp://host:8786``).  The payload (the case, the scatter, the
    options and the nominal controllers: tens of kB) goes once to every worker; each task pins BLAS to one
    thread; each finished chunk is written to ``--out``/robustness.chunks/ at once, so a killed run started
    again with the same options computes only the missing chunks, and the records are read back from there
    (never all in memory) to write robustness.json; the folder is removed once the set is written.  What does
    not scale is the nominal design (once, about 3 CPU seconds), which the workers receive rather than redo.
"""

from .beam import Payload, close_loops, evaluate, evaluate_chunk, nominal_set, perturbed_truth_plant  # noqa: F401
from .cli import add_parser, cmd_robustness  # noqa: F401
from .output import check_out, write  # noqa: F401
from .report import markdown, plot_png, result_json, result_json_parts, table_lines  # noqa: F401
from .run import RunResult, run  # noqa: F401
from .scatter import Perturbation, Scatter, apply, draw, mc_elements, snap_offset  # noqa: F401
from .settings import (CHUNKS_DIR, DEFAULT_CHUNK, DEFAULT_OUT, DEFAULT_SAMPLES, DEFAULT_SEED, FILES,  # noqa: F401
                       GATE_ALPHA, GATE_DELAY_SAMPLES, MAX_SAMPLES, RobustnessError, check_arguments)
from .statistics import summarise  # noqa: F401
