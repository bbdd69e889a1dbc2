"""``smartbeam sweep``: design-space sweeps over the patch pair's placement, on the pool or on Dask.

    smartbeam sweep [--case FILE] [--start A:B:N] [--length A:B:N] [--points FILE.csv] [--controllers IDS]
                    [--beams N] [--seed S] [--best K] [--out DIR] [--jobs J] [--scheduler local[:N]|ADDRESS]
                    [--chunk N]

The design points (:mod:`.grid`), the placement metrics (:mod:`.placement`: Gawronski's modal norms, Hac &
Liu's Gramian placement), one point's evaluation (:mod:`.point`), the run (:mod:`.run`: chunks of points on
smartbeam.studies.executor, resumable), the outputs (:mod:`.report`: sweep.csv, sweep.jsonl, sweep.md,
sweep.json, sweep-map-<id>.png, best/<id>-<rank>.toml), the command (:mod:`.cli`).  The rig's amplifier and
sensor settings are not swept: the case has none yet (issue 15 adds them).
"""

from .cli import add_parser, cmd_sweep  # noqa: F401
from .grid import Point, controller_ids, grid_points, parse_values  # noqa: F401
from .placement import mode_metrics, modal_metrics, spillover_index  # noqa: F401
from .point import SweepPayload, evaluate_point, evaluate_points, placed_case  # noqa: F401
from .run import SweepResult, run_sweep, write_sweep  # noqa: F401
