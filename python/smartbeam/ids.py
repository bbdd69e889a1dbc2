"""Controller ids and laws: the names every command, header and binding shares.

A header id is ``<controller>_<scenario>`` (``lqg_x_initial``); the study names controllers as the paper
(``LQG-x``).  Laws: ``LAW_LINEAR`` (the contract's linear step) and ``LAW_SIGN`` (CAVF's u = A sign(v)).
"""

from __future__ import annotations

# Controller ids of the generated headers: (id prefix, study name).
CONTROLLER_NAMES = (("lqg_x", "LQG-x"), ("lqg_y", "LQG-y"), ("cgvf", "CGVF"), ("cavf", "CAVF"))



SCENARIO_IDS = (("initial", "initial"), ("white_noise", "white-noise"))



CONTROLLER_IDS = tuple(f"{n}_{s}" for n, _ in CONTROLLER_NAMES for s, _ in SCENARIO_IDS)



ID_PARTS = {f"{n}_{s}": (name, sc) for n, name in CONTROLLER_NAMES for s, sc in SCENARIO_IDS}  # id -> (name, scenario)



LAW_LINEAR = 0



LAW_SIGN = 1
