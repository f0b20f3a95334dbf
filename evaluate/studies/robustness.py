"""The robustness study: Monte-Carlo comparison on ``field`` and M4 under current and parameter error.

    python -m evaluate robustness --out results/robustness [--overwrite] [--backend local|ray] [--workers 2]

Two parts (every number measured in the run; the defaults are the published study):

**A. field Monte Carlo** -- M1, M2, M3, M4 and M4 + residual (``agents.residual:ResidualPolicy``, the shipped policy
``agents/pretrained/m4_residual.json``) on the ``field`` scenario (docs/model.md#scenarios: randomised plant, slowly
varying current up to 0.3 m/s, sensor noise, random initial pose, T200 thrusters, 40 s, 10 ms), one episode per seed
of **200000..200999** (1,000 episodes). This range is disjoint from the scenario's ``train_seeds`` (0..999) and from
its held-out ``eval_seeds`` (100000..100099) on which the residual policy was selected, so no policy has seen these
episodes.
Every policy runs the same episodes (checked with the runner's episode fingerprints).

**B. paper-example-2 sweep** -- M4 on ``paper-example-2`` (helix, benzon thrusters, 70 s, 1 ms, Tc = 5 s) under
a constant current of speed ``v`` in {0, 0.1, ..., 0.5} m/s x a **plant** parameter error ``eps`` in
{0, 10, 20, 30, 40} %. The controller keeps its nominal model (the ``bluerov2`` parameters); the plant's damping
(each linear and quadratic coefficient), added mass (each coefficient) and mass (with weight, buoyancy and
inertia) are each multiplied by an independent ``1 + u eps``, ``u ~ U(-1, 1)`` drawn per episode from its seed
(the scenario's :class:`~rov_gym.scenarios.Randomization` with ``damping_rel = added_mass_rel = mass_rel = eps``,
nothing else randomised). This mismatch comes on top of the one the paper defines (the nominal model has no
restoring forces, CG offset or off-diagonal inertia). A cell holds 16 episodes: for ``v > 0`` four current
directions (0, 90, 180, 270 deg from north towards east, the direction the water flows to), four seeds each; for
``v = 0`` the 16 seeds. Seeds are 300000..300015 in every cell, so the cells share their random draws ``u``
(common random numbers: a cell differs from another only by ``v`` and the scale ``eps``).

Per controller / cell: mean, std, worst and the 90 % CVaR (mean of the worst 10 % of episodes) of the position
RMSE (whole run and steady-state window) and of each DOF's RMSE, the fraction of episodes converged within Tc
(every DOF inside its band ``max(2 % |e(0)|, 1e-3)`` from some time <= Tc to the end), the fraction that entered
the band within Tc, the saturated fraction and the effort. Statistics are over the episodes that did not
diverge; diverged episodes are counted (and count as not converged).

Writes into ``--out`` (refused if it exists unless ``--overwrite``): ``report.md``, ``tables/*.{md,csv,json}``,
``episodes_*.csv`` (one row per episode), ``figures/*.png``, ``config.json`` (command, seeds, grid, versions, git
revision, backend, wall times).
"""

from __future__ import annotations

import argparse
import math
import shlex
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from evaluate.cli_common import (
    BAD_INPUT,
    add_backend_arguments,
    backend_kwargs,
    error_status,
    integer_type,
    prepare_out_dir,
    real_type,
    results_directory,
    seed_item,
    seed_list,
)
from evaluate.engine.ray_backend import run_specs
from evaluate.engine.runner import RunSpec
from evaluate.studies.robustness_report import EXP_EX2, EXP_FIELD
from rov_gym import validation

FIELD_SCENARIO = "field"
EX2_SCENARIO = "paper-example-2"
RESIDUAL_POLICY = {"name": "agents.residual:ResidualPolicy", "label": "M4+residual"}
FIELD_POLICIES: tuple[Any, ...] = ("M1", "M2", "M3", "M4", RESIDUAL_POLICY)
#: Fresh seeds of part A (disjoint from field's train_seeds 0..999 and eval_seeds 100000..100099).
FIELD_SEEDS = tuple(range(200_000, 201_000))
CURRENT_SPEEDS = (0.0, 0.1, 0.2, 0.3, 0.4, 0.5)
CURRENT_DIRECTIONS_DEG = (0.0, 90.0, 180.0, 270.0)
PARAM_ERRORS = (0.0, 0.1, 0.2, 0.3, 0.4)
CELL_EPISODES = 16
EX2_SEED0 = 300_000
#: Stored time-series rates (the metrics always use every sample): 1 Hz on field, 10 Hz on the sweep.
FIELD_DECIMATE = 100
EX2_DECIMATE = 100


@dataclass
class StudyConfig:
    """What the study runs (defaults: the published study)."""

    field_policies: Sequence[Any] = FIELD_POLICIES
    field_seeds: Sequence[int] = FIELD_SEEDS
    field_duration: float | None = None
    speeds: Sequence[float] = CURRENT_SPEEDS
    directions_deg: Sequence[float] = CURRENT_DIRECTIONS_DEG
    param_errors: Sequence[float] = PARAM_ERRORS
    cell_episodes: int = CELL_EPISODES
    ex2_seed0: int = EX2_SEED0
    ex2_duration: float | None = None
    ex2_policy: Any = "M4"
    parts: Sequence[str] = ("field", "ex2")
    rel_band: float = 0.02
    abs_band: float = 1e-3
    tags: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        from evaluate.engine.policies import jsonable

        return jsonable({k: getattr(self, k) for k in self.__dataclass_fields__})


def current_vector(speed: float, direction_deg: float) -> tuple[float, float, float]:
    """Constant current in NED: ``speed`` towards ``direction_deg`` (from north towards east)."""
    a = math.radians(direction_deg)
    return (round(speed * math.cos(a), 12) + 0.0, round(speed * math.sin(a), 12) + 0.0, 0.0)


def field_specs(cfg: StudyConfig) -> list[RunSpec]:
    over = {} if cfg.field_duration is None else {"duration": float(cfg.field_duration)}
    return [RunSpec(FIELD_SCENARIO, pol, seeds=[int(s) for s in cfg.field_seeds], overrides=dict(over),
                    variant=FIELD_SCENARIO, experiment=EXP_FIELD, decimate=FIELD_DECIMATE,
                    rel_band=cfg.rel_band, abs_band=cfg.abs_band, tags={"part": "field"})
            for pol in cfg.field_policies]


def ex2_specs(cfg: StudyConfig) -> list[RunSpec]:
    """One spec per (speed, direction, eps); a cell (speed, eps) holds ``cell_episodes`` episodes."""
    k_dirs = len(cfg.directions_deg)
    if cfg.cell_episodes % k_dirs:
        raise ValueError(f"cell_episodes ({cfg.cell_episodes}) must be a multiple of the number of directions "
                         f"({k_dirs})")
    per_dir = cfg.cell_episodes // k_dirs
    specs = []
    for eps in cfg.param_errors:
        if not 0.0 <= eps < 1.0:
            raise ValueError(f"parameter errors must be in [0, 1), got {eps}")
        for v in cfg.speeds:
            dirs = [(None, list(range(cfg.ex2_seed0, cfg.ex2_seed0 + cfg.cell_episodes)))] if v == 0 else [
                (d, list(range(cfg.ex2_seed0 + j * per_dir, cfg.ex2_seed0 + (j + 1) * per_dir)))
                for j, d in enumerate(cfg.directions_deg)]
            for d, seeds in dirs:
                over: dict[str, Any] = {
                    "current_ned": current_vector(v, d or 0.0),
                    "randomization": {"damping_rel": float(eps), "added_mass_rel": float(eps), "mass_rel": float(eps)},
                }
                if cfg.ex2_duration is not None:
                    over["duration"] = float(cfg.ex2_duration)
                variant = f"v={v:g}|dir={'-' if d is None else f'{d:g}'}|eps={eps:g}"
                specs.append(RunSpec(EX2_SCENARIO, cfg.ex2_policy, seeds=seeds, overrides=over, variant=variant,
                                     experiment=EXP_EX2, decimate=EX2_DECIMATE, label="M4",
                                     rel_band=cfg.rel_band, abs_band=cfg.abs_band,
                                     tags={"part": "ex2", "speed": float(v), "direction_deg": d,
                                           "param_error": float(eps)}))
    return specs


def study_specs(cfg: StudyConfig) -> list[RunSpec]:
    out: list[RunSpec] = []
    if "field" in cfg.parts:
        out += field_specs(cfg)
    if "ex2" in cfg.parts:
        out += ex2_specs(cfg)
    return out


# --------------------------------------------------------------------------------------------------
# command line
# --------------------------------------------------------------------------------------------------
def _floats(items: Sequence[str], name: str) -> list[float]:
    """``["0", "0.1,0.2"] -> [0.0, 0.1, 0.2]``, each a finite number (the error names the option)."""
    out = []
    for it in items:
        for x in str(it).split(","):
            if x.strip():
                try:
                    value = float(x)
                except ValueError:
                    raise ValueError(f"{name} expects numbers, got {x.strip()!r}") from None
                out.append(validation.real_number(value, name))
    return out


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m evaluate robustness", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", required=True, type=Path, help="results directory (refused if it exists)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing results directory")
    p.add_argument("--parts", nargs="+", choices=("field", "ex2"), default=["field", "ex2"])
    p.add_argument("--field-seeds", nargs="+", type=seed_item, default=None, metavar="SEED",
                   help="seeds or ranges of part A (default 200000-200999)")
    p.add_argument("--field-duration", type=real_type(0.0, strict_minimum=True), default=None,
                   help="episode length of part A (default 40 s)")
    p.add_argument("--field-policies", nargs="+", default=None,
                   help="policies of part A (default M1 M2 M3 M4 and M4+residual)")
    p.add_argument("--speeds", nargs="+", default=None, help="current speeds (m/s) of part B (default 0 .. 0.5)")
    p.add_argument("--directions", nargs="+", default=None, help="current directions (deg) (default 0 90 180 270)")
    p.add_argument("--param-errors", nargs="+", default=None,
                   help="plant parameter errors eps (fractions, default 0 0.1 0.2 0.3 0.4)")
    p.add_argument("--cell-episodes", type=integer_type(1), default=CELL_EPISODES,
                   help="episodes per (speed, eps) cell, a multiple of the directions (default 16)")
    p.add_argument("--ex2-duration", type=real_type(0.0, strict_minimum=True), default=None,
                   help="episode length of part B (default 70 s)")
    p.add_argument("--band-rel", type=real_type(0.0), default=0.02, help="convergence band, relative to |e(0)| (0.02)")
    p.add_argument("--band-abs", type=real_type(0.0), default=1e-3, help="convergence band floor (1e-3 m or rad)")
    p.add_argument("--workers", type=integer_type(1), default=None,
                   help="local backend: worker processes (default min(2, CPUs))")
    p.add_argument("--no-figures", action="store_true")
    p.add_argument("--no-progress", action="store_true")
    add_backend_arguments(p)
    return p


def config_from_args(args: argparse.Namespace) -> StudyConfig:
    cfg = StudyConfig(parts=tuple(args.parts), cell_episodes=int(args.cell_episodes),
                      field_duration=args.field_duration, ex2_duration=args.ex2_duration,
                      rel_band=float(args.band_rel), abs_band=float(args.band_abs))
    if args.field_seeds:
        cfg.field_seeds = tuple(seed_list(args.field_seeds) or ())
    if args.field_policies:
        cfg.field_policies = tuple(RESIDUAL_POLICY if p in ("M4+residual", "residual") else p
                                   for p in args.field_policies)
    if args.speeds:
        cfg.speeds = tuple(_floats(args.speeds, "--speeds"))
    if args.directions:
        cfg.directions_deg = tuple(_floats(args.directions, "--directions"))
    if args.param_errors:
        cfg.param_errors = tuple(_floats(args.param_errors, "--param-errors"))
    return cfg


def _load() -> list[float] | None:
    import os

    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:  # pragma: no cover
        return None


def main(argv: Sequence[str] | None = None) -> int:
    from evaluate.studies.robustness_report import write_study

    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    command = ["python -m evaluate robustness", *(shlex.quote(a) for a in argv)]
    try:
        prepare_out_dir(args.out, args.overwrite)  # fail before simulating
        cfg = config_from_args(args)
        specs = study_specs(cfg)  # validate before any simulation
        if not specs:
            raise ValueError("nothing to run")
        stats: dict[str, Any] = {"load_average_start": _load()}
        t0 = time.perf_counter()
        results = run_specs(specs, progress=not args.no_progress, desc="robustness", stats=stats,
                            workers=args.workers, **backend_kwargs(args))
        wall = time.perf_counter() - t0
        stats["load_average_end"] = _load()
        with results_directory(args.out, args.overwrite) as tmp:  # moved into place only when complete
            write_study(results, cfg, tmp, command=command, wall_time=wall, backend_stats=stats,
                        figures=not args.no_figures)
    except (*BAD_INPUT, RuntimeError) as exc:
        return error_status(parser, exc)
    n_ep = sum(r.n_episodes for r in results)
    print(f"{len(results)} runs, {n_ep} episodes, {sum(r.steps for r in results):,} control steps in {wall:.1f} s "
          f"({stats.get('backend')} backend); report: {args.out / 'report.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
