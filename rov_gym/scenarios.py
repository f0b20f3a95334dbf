"""Named, documented scenarios (SPEC.md §5): vehicle, actuator, reference, timing, disturbances.

A :class:`Scenario` is plain data. ``gym.make("ROVTrack-v0", scenario=NAME, **overrides)``
takes one by name and lets any field be overridden (``dt=0.01``, ``tc=7.0``, ...).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np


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
    ``divergence_penalty`` once on divergence. ``e`` is the true (noise-free) tracking error."""

    w_position: float = 1.0
    w_attitude: float = 1.0
    w_effort: float = 0.01
    divergence_penalty: float = 100.0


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
        train_seeds, validation_seeds, test_seeds: Published, disjoint seed lists (randomised scenarios):
            training uses ``train_seeds``; early stopping, checkpoint choice and sweeps use
            ``validation_seeds``; reported numbers use ``test_seeds`` only, which touched neither.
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

    def __post_init__(self) -> None:
        def positive(key: str) -> None:
            v = getattr(self, key)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{key} must be > 0, got {v}")

        for key in ("duration", "dt", "tc", "max_position_error", "max_speed"):
            positive(key)
        if not (0 < self.max_pitch < np.pi / 2):
            raise ValueError(f"max_pitch must be in (0, pi/2) rad, got {self.max_pitch}")
        if int(self.substeps) != self.substeps or self.substeps < 1:
            raise ValueError(f"substeps must be an integer >= 1, got {self.substeps}")
        if self.dt > self.duration:
            raise ValueError(f"dt ({self.dt}) must not exceed duration ({self.duration})")
        for key, n in (("eta0", 6), ("nu0", 6), ("current_ned", 3)):
            arr = np.asarray(getattr(self, key), dtype=float)
            if arr.shape != (n,) or not np.all(np.isfinite(arr)):
                raise ValueError(f"{key} must be {n} finite values, got {getattr(self, key)}")
        if self.t_ss < 0:
            raise ValueError(f"t_ss must be >= 0, got {self.t_ss}")
        sets = {"train_seeds": self.train_seeds, "validation_seeds": self.validation_seeds,
                "test_seeds": self.test_seeds}
        names = list(sets)
        for i, a in enumerate(names):
            for b in names[i + 1:]:
                common = set(sets[a]) & set(sets[b])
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
        """A copy with fields overridden (validated); unknown names raise ``ValueError``."""
        names = {f.name for f in dataclasses.fields(self)}
        unknown = sorted(set(changes) - names)
        if unknown:
            raise ValueError(f"unknown scenario field(s) {unknown}; valid fields: {sorted(names)}")
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict:
        """JSON-friendly dictionary of the scenario."""
        return dataclasses.asdict(self)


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


def available_scenarios() -> list[str]:
    """Names of the bundled scenarios."""
    return sorted(SCENARIOS)


def get_scenario(scenario: str | Scenario, **overrides: object) -> Scenario:
    """A bundled scenario by name (or a given :class:`Scenario`), with fields overridden."""
    if isinstance(scenario, Scenario):
        base = scenario
    elif scenario in SCENARIOS:
        base = SCENARIOS[scenario]
    else:
        raise ValueError(f"unknown scenario {scenario!r}; valid names: {available_scenarios()}")
    if isinstance(overrides.get("randomization"), dict):
        overrides["randomization"] = Randomization(**overrides["randomization"])
    if isinstance(overrides.get("reward"), dict):
        overrides["reward"] = RewardConfig(**overrides["reward"])
    return base.replace(**overrides) if overrides else base
