"""Fuzz test of the case loader (issue 9): random mutations of the built-in case, bounded in count and in time.

Every mutated case either loads and gives finite figures (``smartbeam modes --json`` prints strict JSON, every
number finite) or is refused with one line naming the problem (exit 2).  Never a traceback, never an internal
error (exit 70), never NaN or infinity in the output.  The mutations are drawn from a fixed seed, so a failure
reproduces; the draw that failed is in the assertion message.
"""

from __future__ import annotations

import copy
import json
import math
import random
import time

import pytest

from smartbeam.cli import app as cli
from smartbeam.errors import CaseError
from smartbeam.model.case import builtin_case_path, case_from_dict, tomllib
from smartbeam.control.studyconfig import study_config

SEED = 20260915
N_LOADER = 300          # mutations through the loader and the [study] validation only (cheap)
N_MODEL = 30            # mutations that also build the model and solve its modes (about 0.3 s each)
TIME_BUDGET_S = 90.0    # the model runs stop here whatever their count (CI: the whole suite stays under 15 min)

EXTREMES = [0, -1, 1, 2, 0.5, -0.5, 1e-300, -1e-300, 1e300, -1e300, 1e-12, 1e12, 5e-7, 1e-9, 1e9, 2 ** 63 - 1,
            -(2 ** 63), math.inf, -math.inf, math.nan, True, "x", "", [], [1.0], {}, {"a": 1}]
SMALL_INTS = [-5, -1, 0, 1, 2, 3, 4, 5, 7, 8, 13, 40, 159, 161, 320]


def to_toml(d: dict) -> str:
    """The case as TOML text: the package's own writer (smartbeam.measured.update.dump_toml, which writes the
    updated case files), so that what the fuzzer feeds the loader is what a written case looks like."""
    from smartbeam.measured.update import dump_toml

    return dump_toml(d)


def _leaves(d, path=()):
    if isinstance(d, dict):
        for k, v in d.items():
            yield from _leaves(v, path + (k,))
    elif isinstance(d, list) and d and all(isinstance(x, dict) for x in d):
        for i, v in enumerate(d):
            yield from _leaves(v, path + (i,))
    else:
        yield path


def _get(d, path):
    for p in path:
        d = d[p]
    return d


def mutate(base: dict, rng: random.Random, for_model: bool):
    """A copy of ``base`` with one to three random edits; returns (case dict, description)."""
    d = copy.deepcopy(base)
    what = []
    for _ in range(rng.randint(1, 3)):
        leaves = list(_leaves(d))
        path = rng.choice(leaves)
        parent, key = _get(d, path[:-1]), path[-1]
        old = parent[key]
        op = rng.random()
        if op < 0.1 and isinstance(parent, dict):
            del parent[key]
            what.append(f"del {path}")
            continue
        if op < 0.15 and isinstance(parent, dict):
            parent[f"bogus_{rng.randint(0, 9)}"] = 1.0
            what.append(f"unknown key beside {path}")
            continue
        if "elements" in path or "modes" in path:
            new = rng.choice(SMALL_INTS)  # a huge mesh is refused by its bound, but takes long to refuse nothing
        elif isinstance(old, (int, float)) and not isinstance(old, bool) and op < 0.6:
            new = old * 10.0 ** rng.uniform(-30, 30) * rng.choice([1, 1, -1])  # same sign, other scale
        elif isinstance(old, list) and old and op < 0.7:
            new = [rng.choice(EXTREMES) if rng.random() < 0.5 else x for x in old][: rng.randint(0, len(old) + 1)]
        else:
            new = rng.choice(EXTREMES)
        if for_model and isinstance(new, float) and abs(new) > 1e6 and "study" in path:
            new = 1.0
        parent[key] = new
        what.append(f"{path}: {old!r} -> {new!r}")
    return d, "; ".join(what)


def _finite_json(obj, where="$"):
    if isinstance(obj, dict):
        for k, v in obj.items():
            _finite_json(v, f"{where}.{k}")
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            _finite_json(v, f"{where}[{i}]")
    elif isinstance(obj, float):
        assert math.isfinite(obj), f"non-finite {where} = {obj}"


@pytest.fixture(scope="module")
def base():
    return tomllib.loads(builtin_case_path().read_text(encoding="utf-8"))


def test_loader_fuzz_refuses_or_accepts_never_crashes(base):
    """The loader and the [study] table's validation: a CaseError or a valid case, nothing else."""
    rng = random.Random(SEED)
    outcomes = {"refused": 0, "accepted": 0}
    for i in range(N_LOADER):
        d, what = mutate(base, rng, for_model=False)
        text = to_toml(d)
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError:
            continue  # the writer cannot spell this draw (a key TOML cannot hold); not the loader's business
        try:
            study_config(case_from_dict(data))
            outcomes["accepted"] += 1
        except CaseError as exc:
            assert str(exc).startswith("case field '") and "\n" not in str(exc), (i, what, exc)
            outcomes["refused"] += 1
        except Exception as exc:  # noqa: BLE001 - the point of the test
            pytest.fail(f"draw {i} ({what}): {type(exc).__name__}: {exc}")
    # Not vacuous: both outcomes occur.
    assert outcomes["refused"] > N_LOADER // 3 and outcomes["accepted"] > 5, outcomes


def test_model_fuzz_gives_finite_json_or_one_line(base, tmp_path, capsys):
    """``smartbeam modes --json`` on mutated cases: exit 0 with strict, finite JSON, or exit 2 with one line."""
    rng = random.Random(SEED + 1)
    t_end = time.monotonic() + TIME_BUDGET_S
    done = ok = 0
    for i in range(N_MODEL):
        if time.monotonic() > t_end:
            break
        d, what = mutate(base, rng, for_model=True)
        p = tmp_path / f"m{i}.toml"
        p.write_text(to_toml(d), encoding="utf-8")
        rc = cli.main(["modes", "--case", str(p), "--json"])
        out, err = capsys.readouterr()
        done += 1
        assert rc in (0, 2), f"draw {i} ({what}): exit {rc}: {err}"
        if rc == 0:
            data = json.loads(out, parse_constant=lambda c: pytest.fail(f"draw {i} ({what}): {c} in the JSON"))
            _finite_json(data)
            assert all(f > 0 for f in data["frequencies_hz"]), (i, what)
            ok += 1
        else:
            assert out == "" and err.startswith("smartbeam: error: ") and err.count("\n") == 1, (i, what, err)
    assert done >= 10 and ok >= 1, (done, ok)
