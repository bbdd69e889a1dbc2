"""The robustness run's constants, its option error and the checks of its integer options."""

from __future__ import annotations

import numpy as np

from ...analysis.gate import GATE_MIN_DELAY_SAMPLES, GATE_MIN_DISK_ALPHA
from ...errors import OptionError
from ..executor import default_jobs

GATE_ALPHA = GATE_MIN_DISK_ALPHA               # codegen's gate: disk margin alpha >= 0.3
GATE_DELAY_SAMPLES = GATE_MIN_DELAY_SAMPLES     # and a delay margin >= 2 samples
DEFAULT_SAMPLES = 200
DEFAULT_SEED = 1
DEFAULT_OUT = "smartbeam-robustness"
DEFAULT_CHUNK = 20          # beams per task: ~2 CPU-s, so a task's overhead (ms on Dask) is below 1 %
MAX_SAMPLES = 100_000
MAX_MC_ELEMENTS = 20_000    # the refined mesh: beyond this the FE solve, not the loop, dominates every sample
FILES = ("robustness.md", "robustness.json", "robustness.png")
CHUNKS_DIR = "robustness.chunks"   # the finished chunks of a run in progress (deleted once the files are written)


class RobustnessError(OptionError):
    """A robustness option with a value that is not allowed (names the option): bad input to the CLI."""

    def __init__(self, option: str, value, allowed: str):
        super().__init__(option, value, allowed)
        self.args = (f"{option} {value}: {allowed}",)


def int_arg(option: str, value, minimum: int, maximum: int | None = None) -> int:
    """``value`` as an integer in [minimum, maximum], or a RobustnessError naming ``option``."""
    if isinstance(value, bool):
        raise RobustnessError(option, value, f"must be an integer >= {minimum}")
    try:
        v = int(value) if isinstance(value, (int, np.integer)) else int(str(value).strip(), 10)
    except ValueError:
        raise RobustnessError(option, value, f"must be an integer >= {minimum}") from None
    if v < minimum or (maximum is not None and v > maximum):
        rng = f">= {minimum}" if maximum is None else f"in [{minimum}, {maximum}]"
        raise RobustnessError(option, value, f"must be an integer {rng}")
    return v


def check_arguments(samples, seed, jobs):
    """(samples, seed, jobs) as integers, or a RobustnessError naming the option."""
    samples = int_arg("--samples", samples, 1, MAX_SAMPLES)
    seed = int_arg("--seed", seed, 0, 2 ** 63 - 1)
    jobs = default_jobs() if jobs is None else int_arg("--jobs", jobs, 1, 256)
    return samples, seed, jobs
