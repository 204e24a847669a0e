"""Scripted studies of the reference paper's figures and tables (see studies/README.md).

Each study is a module with ``NAME``, ``TITLE``, ``run(study)`` and ``main(argv)``; run one with
``clearance-hbm study NAME [--quick] [--out DIR]`` or ``python -m studies.MODULE``.
"""

from __future__ import annotations

import importlib
from types import ModuleType

#: command name -> module of studies/, in the paper's order
STUDIES: dict[str, str] = {
    "fig4-5": "fig4_5_clutch_rig",
    "fig6-7": "fig6_7_backlash",
    "fig8": "fig8_linear_nonlinear",
    "fig9": "fig9_harmonics_effect",
    "fig10": "fig10_time_histories",
    "fig11": "fig11_harmonic_db",
    "fig12": "fig12_unstable_parts",
    "fig13": "fig13_mean_crossover",
    "fig14-15": "fig14_15_crossover_h",
    "nmax": "nmax_convergence",
    "timing": "computation_time",
    "nlvib": "nlvib_examples",
    "clutch-design": "clutch_design",
    "subharmonic-map": "subharmonic_map",
    "table3": "table3_identification",
}


def load(name: str) -> ModuleType:
    """The module of study ``name`` (a command name of :data:`STUDIES` or a module name)."""
    from formulation.errors import InputError

    module = STUDIES.get(name, name.replace("-", "_"))
    if module not in STUDIES.values():
        raise InputError(f"unknown study {name!r}; the studies are: {', '.join(STUDIES)}")
    return importlib.import_module(f"studies.{module}")
