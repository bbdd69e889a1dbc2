"""Controller ids and laws: the names every command, header and binding shares.

A header id is ``<controller>_<scenario>`` (``lqg_x_initial``); the study names controllers as the paper
(``LQG-x``), and that is the name every command prints.  Every entry point takes either spelling, in any case,
with ``-`` or ``_`` (:func:`parse_controllers`, :func:`controller_id`).  Laws: ``LAW_LINEAR`` (the contract's
linear step) and ``LAW_SIGN`` (CAVF's u = A sign(v)).
"""

from __future__ import annotations

from .errors import OptionError

# Controller ids of the generated headers: (id prefix, study name).
CONTROLLER_NAMES = (("lqg_x", "LQG-x"), ("lqg_y", "LQG-y"), ("cgvf", "CGVF"), ("cavf", "CAVF"))
SCENARIO_IDS = (("initial", "initial"), ("white_noise", "white-noise"))
CONTROLLER_IDS = tuple(f"{n}_{s}" for n, _ in CONTROLLER_NAMES for s, _ in SCENARIO_IDS)
ID_PARTS = {f"{n}_{s}": (name, sc) for n, name in CONTROLLER_NAMES for s, sc in SCENARIO_IDS}  # id -> (name, scenario)

LAW_LINEAR = 0
LAW_SIGN = 1


def _key(token: str) -> str:
    return str(token).strip().lower().replace("-", "_")


def scenario_id(scenario: str) -> str:
    """The id part of a scenario given as ``"initial"``, ``"white-noise"`` or ``"white_noise"``.

    Parameters
    ----------
    scenario : str
        The scenario, in any case, with ``-`` or ``_``.

    Returns
    -------
    str
        ``"initial"`` or ``"white_noise"``.

    Raises
    ------
    OptionError
        For any other scenario.
    """
    k = _key(scenario)
    for sid, _ in SCENARIO_IDS:
        if k == sid:
            return sid
    raise OptionError("scenario", scenario, "allowed: " + ", ".join(s for _, s in SCENARIO_IDS))


def controller_id(name: str, scenario: str | None = None) -> str:
    """The header id of a controller given by id (``lqg_x_initial``) or by name (``LQG-x``, ``lqg_x``).

    Parameters
    ----------
    name : str
        An id (which names its design, whichever scenario it then runs in) or a controller name, in any case,
        with ``-`` or ``_``.
    scenario : str, optional
        ``"initial"`` or ``"white-noise"``: the design a name takes; required with a name.

    Returns
    -------
    str
        The id, one of :data:`CONTROLLER_IDS`.

    Raises
    ------
    OptionError
        An unknown name, or a name without its scenario.
    """
    k = _key(name)
    if k in CONTROLLER_IDS:   # an id names its design; it may run in either scenario
        return k
    prefixes = {n for n, _ in CONTROLLER_NAMES}
    if k in prefixes:
        if scenario is None:
            raise OptionError("controller", name, "names a controller of both scenarios: give the scenario "
                              "('initial' or 'white-noise') or an id such as " + f"{k}_initial")
        return f"{k}_{scenario_id(scenario)}"
    raise OptionError("controller", name, "unknown; allowed: " + ", ".join(n for _, n in CONTROLLER_NAMES)
                      + " (or " + ", ".join(n for n, _ in CONTROLLER_NAMES) + "), or an id: " + ", ".join(CONTROLLER_IDS))


def display_name(cid: str) -> str:
    """How a header id is printed: the paper's name and the scenario, ``"LQG-x (initial)"``.

    Parameters
    ----------
    cid : str
        A controller id (:data:`CONTROLLER_IDS`).

    Returns
    -------
    str
        The printed name.
    """
    name, scenario = ID_PARTS[cid]
    return f"{name} ({scenario})"


def parse_controllers(spec) -> tuple:
    """Controller ids from a list of ids, names or ``all``, in the canonical order.

    Parameters
    ----------
    spec : str, iterable of str or None
        A comma-separated string or a sequence of ids (``lqg_x_initial``), names (``lqg_x``, ``LQG-x``: both
        scenarios) or ``all``; None is all.

    Returns
    -------
    tuple of str
        The chosen ids in :data:`CONTROLLER_IDS` order, each once.

    Raises
    ------
    OptionError
        An unknown token, a full-state LQR (not run by the firmware) or an empty choice.
    """
    if spec is None:
        return CONTROLLER_IDS
    if isinstance(spec, str):
        tokens = [t.strip() for t in spec.split(",")]
    else:
        tokens = [str(t).strip() for t in spec]
    chosen: set[str] = set()
    names = {n for n, _ in CONTROLLER_NAMES}
    for tok in tokens:
        t = _key(tok)
        if t == "all":
            chosen.update(CONTROLLER_IDS)
        elif t in CONTROLLER_IDS:
            chosen.add(t)
        elif t in names:
            chosen.update(i for i in CONTROLLER_IDS if ID_PARTS[i][0].lower().replace("-", "_") == t)
        elif t in ("lqr_x", "lqr_y") or t.startswith(("lqr_x_", "lqr_y_")):
            raise OptionError("--controllers", tok, "full-state LQR needs the whole modal state measured; the "
                              "firmware runs its output-feedback form, lqg_x / lqg_y")
        else:
            raise OptionError("--controllers", tok, "unknown; allowed: all, " + ", ".join(n for _, n in CONTROLLER_NAMES)
                              + " (or " + ", ".join(n for n, _ in CONTROLLER_NAMES) + "), or "
                              "an id: " + ", ".join(CONTROLLER_IDS))
    if not chosen:
        raise OptionError("--controllers", spec, "names no controller")
    return tuple(i for i in CONTROLLER_IDS if i in chosen)
