"""The paper reproduction (docs/model.md#scenarios): Example 1 (M4, Tc = 4...9 s), Example 2 (M1-M4, 70 s), variants.

The only literal results here are the paper's published Table 4 (docs/model.md#metrics); everything the report
says about them comes from :mod:`evaluate.output.report` comparing measured numbers.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from evaluate.engine.runner import RunSpec

#: Vo et al. (2025), Table 4 (RMSE; m for x, y, z and rad for phi, theta, psi), as transcribed in docs/model.md#metrics.
PAPER_TABLE4: dict[str, tuple[float, ...]] = {
    "M1": (1.8044e-2, 7.157e-3, 1.6382e-2, 1.768e-4, 2.190e-4, 1.777e-4),
    "M2": (2.0615e-2, 8.193e-3, 5.789e-3, 6.606e-4, 3.716e-4, 4.1323e-3),
    "M3": (2.0732e-2, 8.4705e-3, 7.021e-3, 8.923e-4, 4.26e-4, 3.6398e-3),
    "M4": (1.5701e-2, 6.8222e-3, 1.1052e-3, 4.7e-6, 4.5e-6, 3.25e-5),
}

EX1 = "example1"
EX2 = "example2"
EX1_SCENARIO = "paper-example-1"
EX2_SCENARIO = "paper-example-2"
#: Example 1's predefined times (s).
EX1_TCS: tuple[float, ...] = (4.0, 5.0, 6.0, 7.0, 8.0, 9.0)
#: Example 1's variants: the two CG readings of docs/model.md#d1 with the unsaturating ideal actuator, and the
#: benzon thrusters (the scenario's own wide box applies only to the ideal actuator).
EX1_VARIANTS: dict[str, dict[str, Any]] = {
    "bluerov2": {"vehicle": "bluerov2"},
    "bluerov2_cg0": {"vehicle": "bluerov2_cg0"},
    "benzon": {"vehicle": "bluerov2", "actuator": "benzon"},
}
#: Beyond the paper, clearly named: M4 whose nominal model includes the restoring forces g(eta).
EX1_BEYOND: dict[str, tuple[str, dict[str, Any]]] = {
    "bluerov2+restoring": ("M4:include_restoring=True", {"vehicle": "bluerov2"}),
}
EX2_POLICIES: tuple[str, ...] = ("M1", "M2", "M3", "M4")
#: Example 2's variants: the paper's setting (benzon thrusters, no current), the ideal actuator with a box
#: that never saturates, and a constant current.
EX2_VARIANTS: dict[str, dict[str, Any]] = {
    "benzon": {},
    "ideal": {"actuator": "ideal", "wrench_limit": (1e5,) * 6},
    "current": {"current_ned": (0.1, 0.05, 0.0)},
}
#: The variant that is the paper's own setting (compared with the published Table 4).
EX2_PAPER_VARIANT = "benzon"


def paper_specs(*, seeds: Sequence[int] = (0,), decimate: int | None = None, beyond: bool = True,
                overrides: Mapping[str, Any] | None = None, rel_band: float = 0.02,
                abs_band: float = 1e-3) -> list[RunSpec]:
    """Every run of the reproduction: Example 2 (4 policies x 3 variants) and Example 1 (6 Tc x 3 variants,
    plus the beyond-the-paper variant when ``beyond``). ``overrides`` apply to every scenario (e.g. a
    shorter ``duration`` for a smoke test)."""
    extra = dict(overrides or {})
    common = dict(seeds=tuple(seeds), decimate=decimate, rel_band=rel_band, abs_band=abs_band)
    specs: list[RunSpec] = []
    for variant, ov in EX2_VARIANTS.items():
        for pol in EX2_POLICIES:
            specs.append(RunSpec(EX2_SCENARIO, pol, overrides={**ov, **extra}, variant=variant, experiment=EX2,
                                 label=pol, tags={"variant": variant}, **common))
    ex1 = {v: ("M4", ov) for v, ov in EX1_VARIANTS.items()}
    if beyond:
        ex1.update(EX1_BEYOND)
    for variant, (pol, ov) in ex1.items():
        for tc in EX1_TCS:
            specs.append(RunSpec(EX1_SCENARIO, pol, overrides={**ov, "tc": tc, **extra}, variant=variant,
                                 experiment=EX1, label=f"Tc={tc:g}", tags={"tc": tc, "variant": variant}, **common))
    return specs
