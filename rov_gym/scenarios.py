"""Named, documented scenarios (docs/model.md#scenarios): vehicle, actuator, reference, timing, disturbances.

A :class:`Scenario` is plain data. ``gym.make("ROVTrack-v0", scenario=NAME, **overrides)``
takes one by name and lets any field be overridden (``dt=0.01``, ``tc=7.0``, ...).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rov_gym import validation
from rov_gym.ocean import OceanConditions
from rov_gym.suite import suite_task_fields


@dataclass(frozen=True)
class Randomization:
    """Per-episode randomisation of the plant and the environment (all drawn from ``reset(seed)``).

    Attributes:
        damping_rel, added_mass_rel, mass_rel: Half-widths of uniform multiplicative
            perturbations (0.2 = ±20 %), per coefficient.
        weight_minus_buoyancy: Half-width (N) of a uniform shift of ``W - B`` (applied to B).
        current_speed_max: Mean current speed drawn in ``[0, max]`` (m/s), random horizontal
            direction; it then varies slowly (period ``current_period``) by ``±current_variation``
            of its mean and turns by up to ``current_turn`` rad, so it stays below ``max`` x (1 + variation).
        initial_position, initial_attitude: Half-widths of a uniform offset of ``eta0`` (m, rad).
        noise_position, noise_angle, noise_velocity, noise_angular_rate: Sensor noise
            standard deviations (m, rad, m/s, rad/s) added to the observation.

    Every field is a finite number ``>= 0`` (``current_period > 0``; the three relative half-widths
    below 1, so that every perturbed coefficient stays positive), checked here, at construction.
    A ``randomization={...}`` override of a scenario changes only the keys it names (the others
    keep the scenario's values, e.g. ``field``'s noise), see :meth:`Scenario.replace`.
    """

    damping_rel: float = 0.0
    added_mass_rel: float = 0.0
    mass_rel: float = 0.0
    weight_minus_buoyancy: float = 0.0
    current_speed_max: float = 0.0
    current_variation: float = 0.25
    current_turn: float = 0.3
    current_period: float = 60.0
    initial_position: float = 0.0
    initial_attitude: float = 0.0
    noise_position: float = 0.0
    noise_angle: float = 0.0
    noise_velocity: float = 0.0
    noise_angular_rate: float = 0.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            name = f"randomization.{f.name}"
            value = getattr(self, f.name)
            if f.name in _RELATIVE_HALF_WIDTHS:
                v = validation.real_number(value, name, minimum=0.0, maximum=1.0, strict_maximum=True)
            elif f.name == "current_period":
                v = validation.real_number(value, name, minimum=0.0, strict_minimum=True)
            else:
                v = validation.real_number(value, name, minimum=0.0)
            object.__setattr__(self, f.name, v)

    @property
    def has_noise(self) -> bool:
        return any(v > 0 for v in (self.noise_position, self.noise_angle, self.noise_velocity,
                                   self.noise_angular_rate))

    @property
    def noise_std(self) -> np.ndarray:
        """Standard deviations of the 12 measured states ``[eta, nu]``."""
        return np.repeat([self.noise_position, self.noise_angle, self.noise_velocity, self.noise_angular_rate], 3)


@dataclass(frozen=True)
class RewardConfig:
    """``r = -(w_position |e_p|^2 + w_attitude |ssa(e_Theta)|^2) - w_effort |a|^2``, and
    ``divergence_penalty`` once on divergence. ``e`` is the true (noise-free) tracking error.

    Every weight is a finite number ``>= 0`` (checked here), so the reward is never positive; with the
    position error clipped to the scenario's ``max_position_error`` (it is larger only on the step
    that diverges) the reward is bounded below, hence always finite (:class:`Scenario` checks the bound).
    """

    w_position: float = 1.0
    w_attitude: float = 1.0
    w_effort: float = 0.01
    divergence_penalty: float = 100.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, validation.real_number(getattr(self, f.name), f"reward.{f.name}",
                                                                     minimum=0.0))

    def worst_reward(self, max_position_error: float) -> float:
        """The lowest reward a step can give: position error ``max_position_error`` per axis, attitude
        error ``pi`` per angle, ``|a_i| = 1``, and the divergence penalty."""
        limit = np.float64(max_position_error)
        with np.errstate(over="ignore"):  # an unbounded worst case is inf, for the caller to refuse
            worst = self.w_position * 3.0 * limit * limit + self.w_attitude * 3.0 * np.pi**2 + self.w_effort * 6.0
        return -float(worst + self.divergence_penalty)


#: Randomization fields that scale a coefficient by ``1 + U(-rel, rel)``: must stay below 1.
_RELATIVE_HALF_WIDTHS = ("damping_rel", "added_mass_rel", "mass_rel")


def _as_config(cls: type, value: Any, name: str, base: Any = None) -> Any:
    """A :class:`RewardConfig` / :class:`Randomization` / ``OceanConditions`` from an instance or a dict of its
    fields: a dict changes the given keys of ``base`` (the scenario's current configuration), or of the class
    defaults when there is none; unknown keys raise ``ValueError`` listing the valid ones."""
    return validation.dataclass_from(cls, value, name, base=base)


@dataclass(frozen=True)
class Scenario:
    """One simulation set-up.

    Attributes:
        name, description: Identity and a one-line summary.
        vehicle: Bundled vehicle name (``rov_gym.params.available_vehicles()``).
        actuator: ``"ideal"``, ``"benzon"`` or ``"t200"``.
        wrench_limit: Box of the ``ideal`` actuator (N, N·m); ignored otherwise.
        trajectory: ``"helix"`` or ``"setpoint"``; ``trajectory_kwargs`` its parameters.
        eta0, nu0: Initial state (before randomisation).
        duration: Episode length (s); the episode is truncated after ``round(duration / dt)`` steps.
        dt: Control period (s): one ``step`` holds the action for ``dt`` (zero-order hold).
        substeps: RK4 physics sub-steps per control period.
        tc: The predefined time ``Tc`` (s) the scenario asks the predefined-time controllers to use.
        current_ned: Constant ocean current in NED (m/s), added to any randomised current.
        randomization: Per-episode randomisation; ``None`` for a deterministic scenario.
        reward: Reward weights.
        t_ss: Start of the steady-state window for metrics (s).
        max_position_error, max_speed, max_pitch: Divergence limits (m, m/s or rad/s, rad).
        conditions: Ocean and navigation models (:class:`rov_gym.ocean.OceanConditions`, a dict of its
            fields, or a tier name of :data:`rov_gym.ocean_tiers.TIERS`); ``None``: none of them.
        train_seeds, validation_seeds, test_seeds: Published, disjoint seed lists (randomised scenarios):
            training uses ``train_seeds``; early stopping, checkpoint choice and sweeps use
            ``validation_seeds``; reported numbers use ``test_seeds`` only, which touched neither.

    Every field is validated at construction (types, ranges, sizes; ``duration / dt`` at most
    :data:`rov_gym.validation.MAX_EPISODE_STEPS` steps); the errors name the field, the value and
    the allowed range. ``reward`` and ``randomization`` also accept a dict of their fields.
    """

    name: str
    description: str = ""
    vehicle: str = "bluerov2"
    actuator: str = "benzon"
    wrench_limit: tuple[float, ...] | None = None
    trajectory: str = "helix"
    trajectory_kwargs: dict = field(default_factory=dict)
    eta0: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    nu0: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    duration: float = 70.0
    dt: float = 0.001
    substeps: int = 1
    tc: float = 5.0
    current_ned: tuple[float, float, float] = (0.0, 0.0, 0.0)
    randomization: Randomization | None = None
    reward: RewardConfig = field(default_factory=RewardConfig)
    t_ss: float = 20.0
    max_position_error: float = 50.0
    max_speed: float = 20.0
    max_pitch: float = 1.4
    train_seeds: tuple[int, ...] = ()
    validation_seeds: tuple[int, ...] = ()
    test_seeds: tuple[int, ...] = ()
    conditions: OceanConditions | None = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__  # frozen: normalise the validated values in place
        set_(self, "conditions", _as_conditions(self.conditions))
        for key in ("name", "description", "vehicle", "actuator", "trajectory"):
            if not isinstance(getattr(self, key), str):
                raise TypeError(f"{key} must be a string, got {validation.describe(getattr(self, key))}")
        for key in ("duration", "dt", "tc", "max_position_error", "max_speed"):
            set_(self, key, validation.real_number(getattr(self, key), key, minimum=0.0, strict_minimum=True))
        set_(self, "max_pitch", validation.real_number(self.max_pitch, "max_pitch", minimum=0.0, maximum=np.pi / 2,
                                                       strict_minimum=True, strict_maximum=True))
        set_(self, "substeps", validation.integer(self.substeps, "substeps", minimum=1, maximum=10_000))
        set_(self, "t_ss", validation.real_number(self.t_ss, "t_ss", minimum=0.0))
        if self.dt > self.duration:
            raise ValueError(f"dt ({self.dt}) must not exceed duration ({self.duration})")
        validation.check_size("duration / dt", self.duration / self.dt, validation.MAX_EPISODE_STEPS,
                              "control steps per episode", f"raise dt (got {self.dt:g} s) or shorten duration "
                              f"(got {self.duration:g} s)")
        for key, n in (("eta0", 6), ("nu0", 6), ("current_ned", 3)):
            set_(self, key, tuple(validation.finite_vector(getattr(self, key), key, n).tolist()))
        if self.wrench_limit is not None:
            set_(self, "wrench_limit", tuple(validation.finite_vector(
                self.wrench_limit, "wrench_limit", 6, broadcast_scalar=True, minimum=0.0, strict_minimum=True
            ).tolist()))
        if not isinstance(self.trajectory_kwargs, Mapping):
            raise TypeError(f"trajectory_kwargs must be a dict, got {validation.describe(self.trajectory_kwargs)}")
        if self.randomization is not None:
            set_(self, "randomization", _as_config(Randomization, self.randomization, "randomization"))
        set_(self, "reward", _as_config(RewardConfig, self.reward, "reward"))
        if not np.isfinite(self.reward.worst_reward(self.max_position_error)):
            raise ValueError(f"reward weights {dataclasses.asdict(self.reward)} with max_position_error "
                             f"{self.max_position_error:g} m give an unbounded (infinite) worst-case reward; "
                             "lower the weights")
        sets = {}
        for key in ("train_seeds", "validation_seeds", "test_seeds"):
            seeds = tuple(getattr(self, key))
            for i, s in enumerate(seeds):
                validation.seed(s, f"{key}[{i}]")
            set_(self, key, seeds)
            sets[key] = set(seeds)
        names = list(sets)
        for i, a in enumerate(names):
            for b in names[i + 1:]:
                common = sets[a] & sets[b]
                if common:
                    raise ValueError(f"{a} and {b} must be disjoint; both hold {sorted(common)[:5]}")

    @property
    def eval_seeds(self) -> tuple[int, ...]:
        """The former name of :attr:`validation_seeds` (held-out seeds for selection, not for reported numbers)."""
        return self.validation_seeds

    @property
    def n_steps(self) -> int:
        """Control steps in one episode."""
        return int(round(self.duration / self.dt))

    def replace(self, **changes: object) -> Scenario:
        """A copy with fields overridden (validated); unknown names raise ``ValueError``.

        ``reward`` and ``randomization`` given as dicts change only the keys they name:
        ``field.replace(randomization={"noise_position": 0.05})`` keeps ``field``'s other noise and
        plant randomisation (a :class:`Randomization` object replaces the whole configuration,
        ``randomization=None`` switches it off). ``conditions`` as a dict likewise changes only the parts it
        names of the scenario's conditions (``get_scenario("ocean-nav", conditions={"waves": None})``).
        """
        names = {f.name for f in dataclasses.fields(self)}
        unknown = sorted(set(changes) - names)
        if unknown:
            raise ValueError(f"unknown scenario field(s) {unknown}; valid fields: {sorted(names)}")
        if "reward" in changes:
            changes["reward"] = _as_config(RewardConfig, changes["reward"], "reward", self.reward)
        if isinstance(changes.get("conditions"), Mapping) and self.conditions is not None:
            changes["conditions"] = _as_config(OceanConditions, changes["conditions"], "conditions", self.conditions)
        if changes.get("randomization") is not None:
            changes["randomization"] = _as_config(Randomization, changes["randomization"], "randomization",
                                                  self.randomization)
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict:
        """JSON-friendly dictionary of the scenario."""
        return dataclasses.asdict(self)


def _as_conditions(value: Any) -> OceanConditions | None:
    """``conditions`` from ``None``, an :class:`OceanConditions`, a dict of its fields or a tier name."""
    if value is None or isinstance(value, OceanConditions):
        return value
    if isinstance(value, str):
        from rov_gym.ocean_tiers import TIERS

        if value not in TIERS:
            raise ValueError(f"unknown conditions {value!r}; valid tier names: {sorted(TIERS)}")
        return TIERS[value]
    return _as_config(OceanConditions, value, "conditions")


_FIELD_RANDOMIZATION = Randomization(
    damping_rel=0.2, added_mass_rel=0.2, mass_rel=0.05, weight_minus_buoyancy=2.0,
    current_speed_max=0.3 / 1.25, current_variation=0.25, current_turn=0.3, current_period=60.0,
    initial_position=1.0, initial_attitude=0.2,
    noise_position=0.01, noise_angle=np.deg2rad(0.5), noise_velocity=0.01, noise_angular_rate=np.deg2rad(0.5),
)

SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario(
            name="paper-example-1",
            description="Paper Example 1: hold eta* = [1, 1, 6, 0.5, 0.5, 0.5] from rest at the origin, 10 s, "
                        "ideal actuator wide enough never to saturate (tests the predefined-time property).",
            actuator="ideal",
            wrench_limit=(1e5, 1e5, 1e5, 1e5, 1e5, 1e5),
            trajectory="setpoint",
            trajectory_kwargs={"target": (1.0, 1.0, 6.0, 0.5, 0.5, 0.5)},
            duration=10.0,
            tc=5.0,
            t_ss=5.0,
        ),
        Scenario(
            name="paper-example-2",
            description="Paper Example 2: helix tracking from eta0 = [1, 1, 3, 0, 0, 0.4], 70 s, "
                        "von Benzon's 8-thruster model (±30 N, third-order dynamics), no current.",
            actuator="benzon",
            trajectory="helix",
            eta0=(1.0, 1.0, 3.0, 0.0, 0.0, 0.4),
            duration=70.0,
            tc=5.0,
            t_ss=20.0,
        ),
        Scenario(
            name="field",
            description="Beyond the paper: T200 thrusters ([-40, 50] N, 0.05 s lag), randomised plant "
                        "(damping/added mass ±20 %, mass ±5 %, W-B ±2 N), slowly varying current up to 0.3 m/s, "
                        "sensor noise, random initial pose; 10 ms control period, 40 s.",
            actuator="t200",
            trajectory="helix",
            eta0=(1.0, 1.0, 3.0, 0.0, 0.0, 0.4),
            duration=40.0,
            dt=0.01,
            substeps=2,
            tc=5.0,
            randomization=_FIELD_RANDOMIZATION,
            t_ss=10.0,
            train_seeds=tuple(range(0, 1000)),
            validation_seeds=tuple(range(100_000, 100_100)),
            test_seeds=tuple(range(300_000, 300_200)),
        ),
    )
}


# The reference-suite tasks (rov_gym/suite.py): field conditions, other references, their own seeds.
SCENARIOS.update({name: SCENARIOS["field"].replace(name=name, **changes)
                  for name, changes in suite_task_fields().items()})

# The ocean tiers (rov_gym.ocean_tiers): field under each tier's conditions.
from rov_gym.ocean_tiers import tier_scenarios  # noqa: E402

SCENARIOS.update(tier_scenarios(SCENARIOS["field"]))


def available_scenarios() -> list[str]:
    """Names of the bundled scenarios."""
    return sorted(SCENARIOS)


def get_scenario(scenario: str | Scenario, **overrides: object) -> Scenario:
    """A bundled scenario by name (or a given :class:`Scenario`), with fields overridden."""
    if isinstance(scenario, Scenario):
        base = scenario
    elif isinstance(scenario, str) and scenario in SCENARIOS:
        base = SCENARIOS[scenario]
    elif not isinstance(scenario, str):
        raise TypeError(f"scenario must be a name from {available_scenarios()} or a Scenario, got "
                        f"{validation.describe(scenario)}")
    else:
        raise ValueError(f"unknown scenario {scenario!r}; valid names: {available_scenarios()}")
    return base.replace(**overrides) if overrides else base
