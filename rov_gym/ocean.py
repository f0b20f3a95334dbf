"""Ocean and navigation conditions beyond the paper (docs/ocean.md), as data: current, waves, faults, sensors.

An :class:`OceanConditions` is attached to a :class:`~rov_gym.scenarios.Scenario` as its ``conditions``;
``None`` (every paper scenario and ``field``) switches every model here off. Each part is optional:

* :class:`CurrentModel` -- speed and the two direction angles as saturated first-order Gauss-Markov
  processes (Fossen 2021, ch. 10), stepped by the exact discrete equivalent, with a depth profile;
* :class:`WaveModel` -- linear (Airy) deep-water waves from a JONSWAP / Pierson-Moskowitz spectrum;
* :class:`ThrusterFault` -- loss of effectiveness or a stuck thruster from a random onset time;
* :class:`Navigation` -- AHRS, gyro, DVL, pressure depth, USBL and accelerometer (:class:`SensorSpec`: rate,
  latency, noise, bias, dropouts) and what the controller observes (``true+noise``, ``raw``, ``estimator``).

The NumPy functions here (spectrum, wave components, orbital kinematics, Gauss-Markov step, depth profile)
are the reference formulas; the compiled per-step code in :mod:`rov_gym._ocean_kernels` evaluates the same
ones per environment and is tested against them.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rov_gym import validation

#: Gravity (m/s^2): the deep-water dispersion relation ``omega^2 = g k``, the accelerometer's specific force.
GRAVITY = 9.81

CURRENT_PROFILES = ("uniform", "linear", "power")
SPECTRA = ("jonswap", "pierson-moskowitz")
FAULT_KINDS = ("loss", "stuck")
BIAS_KINDS = ("none", "random_walk", "gauss_markov")
DROPOUT_KINDS = ("none", "iid", "burst")
OBSERVATION_MODES = ("true+noise", "raw", "estimator")
SENSOR_NAMES = ("ahrs", "gyro", "dvl", "depth", "usbl", "accel")


def _number(obj: Any, key: str, prefix: str, **bounds: Any) -> None:
    object.__setattr__(obj, key, validation.real_number(getattr(obj, key), f"{prefix}.{key}", **bounds))


def _choice(obj: Any, key: str, prefix: str, options: tuple[str, ...]) -> None:
    value = getattr(obj, key)
    if not isinstance(value, str):
        raise TypeError(f"{prefix}.{key} must be one of {list(options)}, got {validation.describe(value)}")
    if value not in options:
        raise ValueError(f"{prefix}.{key} must be one of {list(options)}, got {value!r}")


def _vector3(obj: Any, key: str, prefix: str) -> None:
    arr = validation.finite_vector(getattr(obj, key), f"{prefix}.{key}", 3, broadcast_scalar=True, minimum=0.0)
    object.__setattr__(obj, key, tuple(arr.tolist()))


def _as_part(cls: type, value: Any, name: str) -> Any:
    """An instance of ``cls`` from itself, ``None`` or a dict of its fields (unknown keys raise ``ValueError``)."""
    return validation.dataclass_from(cls, value, name, allow_none=True)


# ------------------------------------------------------------------------------------------ current
@dataclass(frozen=True)
class CurrentModel:
    """Current speed ``V_c`` and angles ``alpha_c`` (vertical), ``beta_c`` (horizontal) as saturated Gauss-Markov
    processes ``x_dot + mu x = w`` about a mean (Fossen 2021, §10.3), and a depth profile of the speed.

    Each process is given by its stationary mean, stationary standard deviation ``std = sigma / sqrt(2 mu)``
    and correlation time ``tau = 1 / mu``; it is saturated to its bounds. NED current:
    ``v_c = V_c f(z) [cos alpha cos beta, sin beta, sin alpha cos beta]`` with the depth factor ``f``
    (:func:`depth_factor`).

    Attributes:
        speed_mean, speed_std, speed_tau: Speed process (m/s, m/s, s); ``speed_min <= V_c <= speed_max``.
        heading: Mean horizontal direction ``beta`` (rad, the direction the water flows to); ``None``:
            uniform in ``[-pi, pi)`` per episode.
        heading_std, heading_tau, heading_max_deviation: Direction process (rad, s); ``|beta - mean| <= max``.
        vertical_std, vertical_tau, vertical_max: Vertical angle ``alpha`` about 0 (rad, s); ``|alpha| <= max``.
        profile: ``"uniform"``, ``"linear"`` (``f = (d - z) / d``, zero at the seabed) or ``"power"``
            (``f = ((d - z) / d)^exponent`` above the seabed at depth ``d = OceanConditions.water_depth``).
        exponent: Power-law exponent (1/7: the classic turbulent boundary layer).
        update_period: Time (s) between two steps of the processes (rounded to whole control periods, at least
            one); the current is held in between. The exact discretisation keeps the statistics for any step.
    """

    speed_mean: float = 0.2
    speed_std: float = 0.05
    speed_tau: float = 60.0
    speed_min: float = 0.0
    speed_max: float = 0.5
    heading: float | None = None
    heading_std: float = 0.2
    heading_tau: float = 120.0
    heading_max_deviation: float = 0.6
    vertical_std: float = 0.02
    vertical_tau: float = 60.0
    vertical_max: float = 0.1
    profile: str = "uniform"
    exponent: float = 1.0 / 7.0
    update_period: float = 0.1

    def __post_init__(self) -> None:
        p = "conditions.current"
        for key in ("speed_std", "heading_std", "vertical_std", "speed_min"):
            _number(self, key, p, minimum=0.0)
        for key in ("speed_tau", "heading_tau", "vertical_tau", "exponent", "update_period"):
            _number(self, key, p, minimum=0.0, strict_minimum=True)
        _number(self, "speed_max", p, minimum=self.speed_min)
        _number(self, "speed_mean", p, minimum=self.speed_min, maximum=self.speed_max)
        _number(self, "heading_max_deviation", p, minimum=0.0, maximum=np.pi)
        _number(self, "vertical_max", p, minimum=0.0, maximum=np.pi / 2)
        if self.heading is not None:
            _number(self, "heading", p, minimum=-np.pi, maximum=np.pi)
        _choice(self, "profile", p, CURRENT_PROFILES)


def gauss_markov_coefficients(tau: float, std: float, h: float) -> tuple[float, float]:
    """``(a, b)`` of the exact discrete step ``x_{k+1} = mean + a (x_k - mean) + b n_k`` over ``h`` seconds.

    ``a = exp(-mu h)``, ``b = sigma sqrt((1 - exp(-2 mu h)) / (2 mu)) = std sqrt(1 - a^2)`` with ``mu = 1 / tau``
    and the stationary standard deviation ``std = sigma / sqrt(2 mu)``: the process keeps its stationary
    variance ``std^2`` and its correlation ``exp(-|t| / tau)`` for any step ``h``.
    """
    a = math.exp(-h / tau)
    return a, std * math.sqrt(-math.expm1(-2.0 * h / tau))


def gauss_markov_step(x: np.ndarray, mean: np.ndarray, a: float, b: float, noise: np.ndarray,
                      lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """One exact step of a saturated Gauss-Markov process (the reference of the compiled step)."""
    return np.clip(mean + a * (x - mean) + b * noise, lo, hi)


def depth_factor(z: np.ndarray, profile: str, water_depth: float, exponent: float) -> np.ndarray:
    """Speed factor of the current at depth ``z`` (m, down): 1 at the surface, shaped by ``profile``."""
    z = np.asarray(z, dtype=float)
    if profile == "uniform":
        return np.ones_like(z)
    rel = np.clip((water_depth - z) / water_depth, 0.0, 1.0)
    return rel if profile == "linear" else rel**exponent


def current_ned(speed: np.ndarray, alpha: np.ndarray, beta: np.ndarray) -> np.ndarray:
    """``V [cos alpha cos beta, sin beta, sin alpha cos beta]`` (docs/ocean.md), shape ``(..., 3)``."""
    return np.stack([speed * np.cos(alpha) * np.cos(beta), speed * np.sin(beta),
                     speed * np.sin(alpha) * np.cos(beta)], axis=-1)


# ------------------------------------------------------------------------------------------ waves
@dataclass(frozen=True)
class WaveModel:
    """Linear deep-water waves from a spectrum, as ``n_components`` regular waves with random phases.

    Attributes:
        hs, tp: Significant wave height (m) and peak period (s).
        spectrum: ``"jonswap"`` (peak enhancement ``gamma``) or ``"pierson-moskowitz"`` (``gamma = 1``).
        gamma: JONSWAP peak enhancement factor (3.3: the North Sea mean).
        direction: Mean direction the waves travel to (rad, from north); ``None``: uniform per episode.
        spreading: Exponent ``s`` of the directional spreading ``cos^(2s)((chi - mean) / 2)``; ``None``:
            long-crested (every component along the mean direction).
        n_components: Regular waves per episode (one random frequency in each of equal bins of
            ``[omega_min_factor, omega_max_factor] x omega_p``).
        update_period: Time (s) between exact evaluations of the orbital kinematics at the vehicle (rounded to
            a whole number of control periods, at least one); in between the velocity is extrapolated with the
            acceleration (first-order hold) and the acceleration held.
    """

    hs: float = 0.5
    tp: float = 6.0
    spectrum: str = "jonswap"
    gamma: float = 3.3
    direction: float | None = None
    spreading: float | None = 10.0
    n_components: int = 16
    omega_min_factor: float = 0.5
    omega_max_factor: float = 4.0
    update_period: float = 0.05

    def __post_init__(self) -> None:
        p = "conditions.waves"
        _number(self, "hs", p, minimum=0.0)
        _number(self, "tp", p, minimum=0.0, strict_minimum=True)
        _choice(self, "spectrum", p, SPECTRA)
        _number(self, "gamma", p, minimum=1.0, maximum=20.0)
        if self.direction is not None:
            _number(self, "direction", p, minimum=-np.pi, maximum=np.pi)
        if self.spreading is not None:
            _number(self, "spreading", p, minimum=0.0, maximum=1000.0)
        object.__setattr__(self, "n_components", validation.integer(self.n_components, f"{p}.n_components",
                                                                    minimum=1, maximum=256))
        _number(self, "omega_min_factor", p, minimum=0.0, strict_minimum=True)
        _number(self, "omega_max_factor", p, minimum=self.omega_min_factor, strict_minimum=True)
        _number(self, "update_period", p, minimum=0.0, strict_minimum=True)

    @property
    def peak_frequency(self) -> float:
        """``omega_p = 2 pi / Tp`` (rad/s)."""
        return 2.0 * np.pi / self.tp


def wave_spectrum(omega: np.ndarray, hs: float, tp: float, gamma: float = 3.3) -> np.ndarray:
    """JONSWAP ``S(omega)`` (m^2 s/rad) scaled so that ``int_0^inf S d omega = hs^2 / 16``; ``gamma = 1``: PM.

    ``S = alpha g^2 omega^-5 exp(-1.25 (omega_p / omega)^4) gamma^r``,
    ``r = exp(-(omega - omega_p)^2 / (2 sigma^2 omega_p^2))``, ``sigma = 0.07`` below the peak and 0.09 above;
    ``alpha`` from the integral (evaluated numerically on a fine grid).
    """
    wp = 2.0 * np.pi / tp
    m0 = _unscaled_zeroth_moment(float(wp), float(gamma))
    return hs**2 / 16.0 / m0 * _spectrum_shape(omega, wp, gamma)


def _spectrum_shape(omega: np.ndarray, wp: float, gamma: float) -> np.ndarray:
    """``g^2 omega^-5 exp(-1.25 (omega_p / omega)^4) gamma^r`` (JONSWAP without ``alpha``)."""
    w = np.asarray(omega, dtype=float)
    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
        sigma = np.where(w <= wp, 0.07, 0.09)
        r = np.exp(-((w - wp) ** 2) / (2.0 * sigma**2 * wp**2))
        s = GRAVITY**2 * w**-5.0 * np.exp(-1.25 * (wp / w) ** 4) * gamma**r
    return np.where(w > 0, s, 0.0)


@functools.lru_cache(maxsize=64)
def _unscaled_zeroth_moment(wp: float, gamma: float) -> float:
    """``int S d omega`` of :func:`_spectrum_shape` (trapezoid on a fine grid; cached: every reset draws waves)."""
    grid = np.linspace(0.05 * wp, 40.0 * wp, 200_001)
    values = _spectrum_shape(grid, wp, gamma)
    return float(np.sum(0.5 * (values[1:] + values[:-1]) * np.diff(grid)))


def draw_wave_components(model: WaveModel, rng: np.random.Generator) -> np.ndarray:
    """One episode's components ``(n, 5)``: amplitude ``a = sqrt(2 S(omega) d omega)``, ``omega``, ``k = omega^2/g``,
    direction ``chi``, phase ``phi`` (random frequency within each bin, uniform phases, spread directions)."""
    n, wp = model.n_components, model.peak_frequency
    gamma = model.gamma if model.spectrum == "jonswap" else 1.0
    edges = np.linspace(model.omega_min_factor * wp, model.omega_max_factor * wp, n + 1)
    d_omega = np.diff(edges)
    omega = edges[:-1] + rng.uniform(0.0, 1.0, n) * d_omega
    amp = np.sqrt(2.0 * wave_spectrum(omega, model.hs, model.tp, gamma) * d_omega)
    mean_dir = rng.uniform(-np.pi, np.pi) if model.direction is None else model.direction
    chi = np.full(n, mean_dir) if model.spreading is None else mean_dir + _spread_offsets(model.spreading, n, rng)
    phase = rng.uniform(-np.pi, np.pi, n)
    return np.stack([amp, omega, omega**2 / GRAVITY, chi, phase], axis=1)


def _spread_offsets(s: float, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` draws from ``cos^(2s)(d / 2)`` on ``(-pi, pi]`` by rejection (the density's peak is 1 at ``d = 0``)."""
    out = np.empty(0)
    while out.size < n:
        d = rng.uniform(-np.pi, np.pi, 4 * n)
        out = np.concatenate([out, d[rng.uniform(0.0, 1.0, d.size) < np.cos(0.5 * d) ** (2.0 * s)]])
    return out[:n]


def surface_elevation(components: np.ndarray, x: float, y: float, t: np.ndarray) -> np.ndarray:
    """``zeta(t) = sum a cos(theta)``, ``theta = k (x cos chi + y sin chi) - omega t + phi`` (m, up)."""
    a, w, k, chi, phi = components.T
    theta = k * (x * np.cos(chi) + y * np.sin(chi)) - w * np.asarray(t, dtype=float)[..., None] + phi
    return np.sum(a * np.cos(theta), axis=-1)


def orbital_kinematics(components: np.ndarray, x: float, y: float, z: float, t: float
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Orbital velocity and its time derivative (NED, m/s and m/s^2) at ``(x, y, z)``, ``z >= 0`` down.

    Per component: horizontal ``omega a e^{-kz} cos(theta)`` along ``chi``, vertical ``-omega a e^{-kz} sin(theta)``
    (docs/ocean.md); the acceleration is the derivative in ``t`` at the fixed point. Above the surface
    (``z < 0``) the surface values are taken.
    """
    a, w, k, chi, phi = components.T
    theta = k * (x * np.cos(chi) + y * np.sin(chi)) - w * t + phi
    amp = w * a * np.exp(-k * max(z, 0.0))
    c, s = np.cos(theta), np.sin(theta)
    vel = np.array([np.sum(amp * c * np.cos(chi)), np.sum(amp * c * np.sin(chi)), -np.sum(amp * s)])
    acc = np.array([np.sum(w * amp * s * np.cos(chi)), np.sum(w * amp * s * np.sin(chi)), np.sum(w * amp * c)])
    return vel, acc


# ------------------------------------------------------------------------------------------ faults
@dataclass(frozen=True)
class ThrusterFault:
    """A thruster fault per episode, unknown to the controller (reported in ``info``).

    With probability ``probability`` an episode gets a fault of ``n_thrusters`` distinct random thrusters from
    an onset time uniform in ``[onset_min, onset_max]`` (s): ``"loss"`` multiplies each one's command by
    ``1 - lambda`` (``lambda`` uniform in ``[loss_min, loss_max]`` per thruster; the thruster's own dynamics then
    lag the change), ``"stuck"`` holds its command at the value it had at the onset.
    """

    kind: str = "loss"
    probability: float = 1.0
    n_thrusters: int = 1
    loss_min: float = 0.3
    loss_max: float = 0.8
    onset_min: float = 5.0
    onset_max: float = 20.0

    def __post_init__(self) -> None:
        p = "conditions.fault"
        _choice(self, "kind", p, FAULT_KINDS)
        _number(self, "probability", p, minimum=0.0, maximum=1.0)
        object.__setattr__(self, "n_thrusters", validation.integer(self.n_thrusters, f"{p}.n_thrusters", minimum=1,
                                                                   maximum=64))
        _number(self, "loss_min", p, minimum=0.0, maximum=1.0)
        _number(self, "loss_max", p, minimum=self.loss_min, maximum=1.0)
        _number(self, "onset_min", p, minimum=0.0)
        _number(self, "onset_max", p, minimum=self.onset_min)


# ------------------------------------------------------------------------------------------ sensors
@dataclass(frozen=True)
class SensorSpec:
    """One navigation sensor: what it samples, how often, how late, how wrong, how often lost.

    Attributes:
        rate: Sample rate (Hz), rounded to a whole number of control periods (at most one sample a period).
        latency: Delay (s) from measurement to delivery, rounded to whole control periods.
        noise: White-noise standard deviation per axis (sensor units; one value or three).
        bias: ``"none"``, ``"random_walk"`` (``b_{k+1} = b_k + bias_walk sqrt(h) n_k``) or ``"gauss_markov"``
            (stationary std ``bias_std``, correlation time ``bias_tau``; exact step).
        bias_std: Per-axis std of the initial bias (and the Gauss-Markov stationary std).
        bias_walk: Per-axis random-walk intensity (units / sqrt(s)).
        bias_tau: Gauss-Markov correlation time (s).
        dropout: ``"none"``, ``"iid"`` (each sample lost with ``dropout_probability``) or ``"burst"`` (a two-state
            Markov chain lost ``dropout_probability`` of the time on average, bursts of ``burst_length`` samples
            on average).
        max_altitude: DVL only: no bottom lock (sample invalid) above this altitude over the seabed (m).
        range_noise: USBL only: extra noise std as a fraction of the slant range from the origin (0.01 = 1 %).
        outlier_probability, outlier_std: USBL only: a fix is an outlier with this probability, off by this std (m).
    """

    rate: float
    latency: float = 0.0
    noise: tuple[float, ...] | float = 0.0
    bias: str = "none"
    bias_std: tuple[float, ...] | float = 0.0
    bias_walk: tuple[float, ...] | float = 0.0
    bias_tau: float = 300.0
    dropout: str = "none"
    dropout_probability: float = 0.0
    burst_length: float = 1.0
    max_altitude: float = math.inf
    range_noise: float = 0.0
    outlier_probability: float = 0.0
    outlier_std: float = 0.0

    def validate(self, name: str) -> SensorSpec:
        """Check every field (errors name ``conditions.navigation.<name>.<field>``); return ``self``."""
        p = f"conditions.navigation.{name}"
        _number(self, "rate", p, minimum=0.0, strict_minimum=True)
        _number(self, "latency", p, minimum=0.0, maximum=10.0)
        for key in ("noise", "bias_std", "bias_walk"):
            _vector3(self, key, p)
        _choice(self, "bias", p, BIAS_KINDS)
        _number(self, "bias_tau", p, minimum=0.0, strict_minimum=True)
        _choice(self, "dropout", p, DROPOUT_KINDS)
        _number(self, "dropout_probability", p, minimum=0.0, maximum=1.0, strict_maximum=True)
        _number(self, "burst_length", p, minimum=1.0)
        _number(self, "max_altitude", p, minimum=0.0, strict_minimum=True, finite=False)
        for key in ("range_noise", "outlier_std"):
            _number(self, key, p, minimum=0.0)
        _number(self, "outlier_probability", p, minimum=0.0, maximum=1.0)
        return self


def _deg(x: float) -> float:
    return float(np.deg2rad(x))


# Defaults typical of the BlueROV2's sensor set (sources in docs/ocean.md, "Sensor defaults").
DEFAULT_AHRS = SensorSpec(rate=50.0, noise=(_deg(0.2), _deg(0.2), _deg(1.0)), bias="gauss_markov",
                          bias_std=(0.0, 0.0, _deg(2.0)), bias_tau=600.0)
DEFAULT_GYRO = SensorSpec(rate=100.0, noise=_deg(0.1), bias="random_walk", bias_std=_deg(0.05),
                          bias_walk=_deg(0.01))
DEFAULT_DVL = SensorSpec(rate=8.0, latency=0.05, noise=0.01, dropout="burst", dropout_probability=0.05,
                         burst_length=8.0, max_altitude=50.0)
DEFAULT_DEPTH = SensorSpec(rate=20.0, noise=0.002)
DEFAULT_USBL = SensorSpec(rate=1.0, latency=0.5, noise=0.05, range_noise=0.01, dropout="iid",
                          dropout_probability=0.05, outlier_probability=0.03, outlier_std=2.0)
DEFAULT_ACCEL = SensorSpec(rate=100.0, noise=0.02, bias="gauss_markov", bias_std=0.03, bias_tau=300.0)


@dataclass(frozen=True)
class EstimatorConfig:
    """Tuning of the shipped navigation filter (:mod:`rov_gym._ocean_kernels`, equations in docs/ocean.md).

    Attributes:
        accel_psd: Spectral density of the white acceleration error of the position filters ((m/s^2)^2 / Hz): what
            the accelerometer input does not explain (its unestimated bias, noise, gravity leaking through attitude
            errors). The default covers a 0.03 m/s^2 accelerometer bias over a 3 s DVL gap (``b^2 T``).
        gate: Chi-square gate of a USBL fix (3 degrees of freedom; 16.27 = the 99.9 % quantile).
        accelerometer: Predict with the accelerometer (``True``), or with a constant NED velocity (``False``: the
            velocity is then a random walk of density ``accel_psd``; an ablation, docs/ocean.md "Diagnosis").
        heading_bias: Estimate the AHRS heading bias in the horizontal filter (``True``), or treat it as part of the
            heading's white noise (``False``: an ablation).
    """

    accel_psd: float = 3e-3
    gate: float = 16.27
    accelerometer: bool = True
    heading_bias: bool = True

    def __post_init__(self) -> None:
        p = "conditions.navigation.estimator"
        _number(self, "accel_psd", p, minimum=0.0, strict_minimum=True)
        _number(self, "gate", p, minimum=0.0, strict_minimum=True)
        for key in ("accelerometer", "heading_bias"):
            if not isinstance(getattr(self, key), (bool, np.bool_)):
                raise TypeError(f"{p}.{key} must be a bool, got {validation.describe(getattr(self, key))}")
            object.__setattr__(self, key, bool(getattr(self, key)))


@dataclass(frozen=True)
class Navigation:
    """The navigation sensors and what the controller observes.

    Attributes:
        mode: ``"true+noise"`` (the scenario's ``randomization`` noise on the true state; the sensors are
            simulated and reported in ``info`` only), ``"raw"`` (the latest sensor samples, held:
            USBL x, y, pressure depth, AHRS attitude, DVL velocity, gyro rates) or ``"estimator"`` (the shipped
            Kalman filter's estimate). In the last two the scenario's observation noise is not applied.
        ahrs, gyro, dvl, depth, usbl, accel: The sensors (:class:`SensorSpec` or a dict of its fields); ``accel``
            is the IMU's accelerometer (specific force in the body frame), the filter's prediction input.
        estimator: The filter's tuning.
    """

    mode: str = "estimator"
    ahrs: SensorSpec = DEFAULT_AHRS
    gyro: SensorSpec = DEFAULT_GYRO
    dvl: SensorSpec = DEFAULT_DVL
    depth: SensorSpec = DEFAULT_DEPTH
    usbl: SensorSpec = DEFAULT_USBL
    accel: SensorSpec = DEFAULT_ACCEL
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)

    def __post_init__(self) -> None:
        _choice(self, "mode", "conditions.navigation", OBSERVATION_MODES)
        for name in SENSOR_NAMES:
            spec = validation.dataclass_from(SensorSpec, getattr(self, name), f"conditions.navigation.{name}",
                                             base=getattr(type(self), name))  # a dict changes the defaults
            object.__setattr__(self, name, spec.validate(name))
        object.__setattr__(self, "estimator", _as_part(EstimatorConfig, self.estimator,
                                                       "conditions.navigation.estimator"))

    def sensors(self) -> tuple[SensorSpec, ...]:
        """The sensors in the order of :data:`SENSOR_NAMES`."""
        return tuple(getattr(self, n) for n in SENSOR_NAMES)


# ------------------------------------------------------------------------------------------ conditions
@dataclass(frozen=True)
class OceanConditions:
    """The ocean and navigation models of a scenario (each ``None``: off). Combine with any reference:
    ``get_scenario("suite-...", conditions="ocean-nav")`` or ``scenario.replace(conditions=...)``.

    Attributes:
        name: Label (a tier name for the bundled ones).
        current, waves, fault, navigation: The models (an instance, a dict of its fields, or ``None``).
        water_depth: Depth of the seabed (m): the current's depth profile and the DVL's altitude.
    """

    name: str = "custom"
    current: CurrentModel | None = None
    waves: WaveModel | None = None
    fault: ThrusterFault | None = None
    navigation: Navigation | None = None
    water_depth: float = 30.0

    def __post_init__(self) -> None:
        if not isinstance(self.name, str):
            raise TypeError(f"conditions.name must be a string, got {validation.describe(self.name)}")
        for key, cls in (("current", CurrentModel), ("waves", WaveModel), ("fault", ThrusterFault),
                         ("navigation", Navigation)):
            object.__setattr__(self, key, _as_part(cls, getattr(self, key), f"conditions.{key}"))
        _number(self, "water_depth", "conditions", minimum=0.0, strict_minimum=True)

    @property
    def replaces_observation(self) -> bool:
        """Whether the controller sees sensor samples or the estimate instead of the noisy true state."""
        return self.navigation is not None and self.navigation.mode != "true+noise"
