"""Statistics over the beams: fraction stable with its Wilson interval, disk and delay margin quantiles, the
fraction that meets the gate.  One pass over the records, keeping three numbers per beam and controller (the
records themselves may be on disk: smartbeam.studies.executor.Records)."""

from __future__ import annotations

import math

import numpy as np

from ...ids import LAW_SIGN
from .settings import GATE_ALPHA, GATE_DELAY_SAMPLES


def _finite(v):
    return float(v) if v is not None and math.isfinite(v) else None


def quantile(x, q: float) -> float:
    """The empirical q-quantile (a value that occurred: no interpolation, which infinite margins would spoil)."""
    return float(np.quantile(np.asarray(x, dtype=float), q, method="inverted_cdf"))


def wilson(k: int, n: int, z: float = 1.959963984540054):
    """The 95 % Wilson score interval of a fraction k / n."""
    p = k / n
    den = 1.0 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return max(0.0, mid - half), min(1.0, mid + half)


def summarise(recs, controllers: dict) -> dict:
    """id -> fraction stable (with a 95 % Wilson interval), and for the linear laws the disk-margin quantiles
    (an unstable loop counts as alpha = 0) and the fraction that meets the gate."""
    cols: dict[str, tuple[list, list, list]] = {cid: ([], [], []) for cid in controllers}
    n = 0
    for r in recs:
        n += 1
        for cid, (st, al, de) in cols.items():
            loop = r["loops"][cid]
            st.append(bool(loop["stable"]))
            al.append(loop.get("disk_alpha"))
            d = loop.get("delay_margin_samples")
            # A stable loop without a gain crossover has an infinite delay margin (null in the records).
            de.append(math.inf if d is None else d)
    out = {}
    for cid, ctrl in controllers.items():
        st, alphas, delays = cols[cid]
        stable = np.array(st, dtype=bool)
        k = int(stable.sum())
        s = {"name": ctrl.name, "scenario": ctrl.scenario, "law": "sign" if ctrl.law == LAW_SIGN else "linear",
             "stable": k, "samples": n, "fraction_stable": k / n, "fraction_stable_95ci": list(wilson(k, n))}
        if ctrl.law != LAW_SIGN and all(a is not None for a in alphas):
            a = np.asarray(alphas, dtype=float)
            s["disk_alpha"] = {"min": float(a.min()), "p05": quantile(a, 0.05), "median": quantile(a, 0.5),
                               "max": float(a.max())}
            s["fraction_alpha_ge_gate"] = float(np.mean(a >= GATE_ALPHA))
            d = np.array(delays, dtype=float)
            s["delay_margin_samples"] = {"min": _finite(d.min()), "p05": _finite(quantile(d, 0.05)),
                                         "median": _finite(quantile(d, 0.5))}
            s["fraction_meets_gate"] = float(np.mean(stable & (a >= GATE_ALPHA) & (d >= GATE_DELAY_SAMPLES)))
        out[cid] = s
    return out
