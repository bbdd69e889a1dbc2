"""A measurement of a perturbed beam, as a rig would give it (smartbeam.measured.synthetic): for the README's
identify -> codegen example and for trying `smartbeam identify` without a rig.

    python tools/make_measurement.py OUT.csv|OUT.uff [--case CASE] [--core-e 0.96] [--actuator 1.08]
        [--sensor 1.0] [--tip-mass KG] [--damping 0.006,0.004,0.002,0.003] [--noise 0.01] [--highpass 0.5]
        [--lines 2000] [--band 2.0011 450.0013] [--seed 13]
"""

from __future__ import annotations

import argparse
from dataclasses import replace

from smartbeam.measured.frf import write_frf_csv, write_uff
from smartbeam.measured.synthetic import measure
from smartbeam.model.case import load_case


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("out")
    p.add_argument("--case")
    p.add_argument("--core-e", type=float, default=0.96, help="factor on the core's Young's modulus")
    p.add_argument("--actuator", type=float, default=1.08, help="the actuator's coupling scale")
    p.add_argument("--sensor", type=float, default=1.0, help="the sensor's coupling scale")
    p.add_argument("--tip-mass", type=float, default=0.0, help="a tip mass [kg]")
    p.add_argument("--damping", default="0.006,0.004,0.002,0.003")
    p.add_argument("--noise", type=float, default=0.01)
    p.add_argument("--highpass", type=float, default=0.5, help="sensor high-pass corner [Hz]")
    p.add_argument("--lines", type=int, default=2000)
    p.add_argument("--band", type=float, nargs=2, default=(2.0011, 450.0013))
    p.add_argument("--seed", type=int, default=13)
    a = p.parse_args(argv)
    c = load_case(a.case)
    scale = {"actuator": a.actuator, "sensor": a.sensor}
    truth = c.with_changes(core_material=replace(c.core_material, E=c.core_material.E * a.core_e),
                           patches=tuple(replace(q, coupling_scale=scale[q.role]) for q in c.patches),
                           tip_mass=a.tip_mass, damping=tuple(float(z) for z in a.damping.split(",")))
    frf = measure(truth, a.band[0], a.band[1], a.lines, a.noise, a.highpass, a.seed)
    (write_uff if a.out.lower().endswith((".uff", ".unv")) else write_frf_csv)(a.out, frf)
    print(f"{a.out}: {frf.n_lines} lines of {', '.join(frf.channels)} from the perturbed beam "
          f"(core E x {a.core_e}, actuator {a.actuator}, sensor {a.sensor}, tip mass {a.tip_mass} kg)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
