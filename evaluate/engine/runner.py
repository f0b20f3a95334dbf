"""Run a policy on a scenario over seeds and measure it (docs/model.md#metrics).

One :class:`RunSpec` is one (scenario variant, policy) pair over a list of seeds. :func:`run` builds a
native :class:`rov_gym.ROVTrackVectorEnv` with one environment per seed (autoreset disabled),
resets environment ``i`` with ``seeds[i]`` and steps the batch until every episode is truncated or
has diverged. Because every random draw of an episode (plant, current, initial pose, sensor
noise) comes from its seed, every policy run with the same seeds sees the same episodes; each
episode's *fingerprint* (a hash of its first observation, plant parameters, current and, in noisy
scenarios, its noise samples) lets the caller check it.

Metrics are computed at the full control rate; the stored time series are decimated.
:func:`evaluate.engine.tasks.run_many` runs several specs, in worker processes when ``workers > 1``, with one
progress bar.

Sample alignment (control period ``dt``, ``T = n_steps``): sample ``k`` is time ``t_k = k dt``,
``k = 0..T``. ``eta[k]``, ``eta_d[k]`` are the true pose and the reference at ``t_k``;
``tau_request[k]`` is the request held over ``[t_k, t_k+1)`` (the last row repeats the one before);
``tau_applied[k]`` the applied wrench at ``t_k`` (zero at ``t_0``: thrusters start at rest);
``saturated[k]`` whether a thruster saturated over ``[t_k, t_k+1)``.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from agents.base import PredefinedTimePolicy
from evaluate.engine.policies import jsonable, resolve_policy
from evaluate.metrics import tracking as m
from rov_gym import validation

#: Memory allowed for the full-rate arrays of one batch of episodes (bytes); more seeds run in several batches.
MEMORY_BUDGET = 1.0e9
#: Default storage rate of the time series (Hz).
DEFAULT_STORE_RATE = 100.0
#: Steps between progress updates.
PROGRESS_EVERY = 1000



@dataclass
class RunSpec:
    """One (scenario variant, policy) pair over seeds.

    Attributes:
        scenario: Scenario name (``rov_gym.available_scenarios()``).
        policy: Policy spec for :func:`evaluate.engine.policies.resolve_policy` (string or dict).
        seeds: One episode per seed.
        overrides: Scenario field overrides (``tc=7``, ``actuator="ideal"``, ...).
        variant: Name of the scenario variant in tables (default: the scenario name).
        experiment: Group name (``"example1"``, ``"example2"``, ``"run"``).
        label: Policy label in tables (default: from the spec).
        decimate: Store every ``decimate``-th sample (default: :data:`DEFAULT_STORE_RATE`).
        rel_band, abs_band: Convergence band ``|e| <= max(rel_band |e(0)|, abs_band)``.
        t_ss: Start of the steady-state window (default: the scenario's ``t_ss``).
        extra_windows: Further RMSE window starts (s).
        tags: Free-form data carried into the result (e.g. ``{"tc": 7}``).
    """

    scenario: str
    policy: Any
    seeds: Sequence[int] = (0,)
    overrides: Mapping[str, Any] = field(default_factory=dict)
    variant: str = ""
    experiment: str = "run"
    label: str | None = None
    decimate: int | None = None
    rel_band: float = 0.02
    abs_band: float = 1e-3
    t_ss: float | None = None
    extra_windows: Sequence[float] = ()
    tags: Mapping[str, Any] = field(default_factory=dict)

    @functools.cached_property
    def built_scenario(self) -> Any:
        """The :class:`rov_gym.Scenario` of this spec (scenario name with the overrides), built once."""
        from rov_gym import get_scenario

        return get_scenario(self.scenario, **dict(self.overrides))

    @property
    def variant_name(self) -> str:
        return self.variant or self.scenario

    def policy_label(self) -> str:
        if self.label:
            return self.label
        p = self.policy
        if isinstance(p, Mapping):
            return str(p.get("label") or p.get("name") or next(iter(p)))
        return str(p)

    @property
    def key(self) -> str:
        return f"{self.experiment}/{self.variant_name}/{self.policy_label()}"


@dataclass
class RunResult:
    """What :func:`run` measured.

    Attributes:
        spec: The :class:`RunSpec`.
        label: Policy label.
        scenario: ``Scenario.as_dict()`` of the environment actually run.
        policy: :meth:`ResolvedPolicy.describe` of the policy.
        seeds: The seeds, one per episode.
        windows: RMSE windows ``label -> t_start``.
        window_roles: ``"whole"`` / ``"tc"`` / ``"ss"`` -> window label (see :func:`metric_windows`).
        metrics: Per-episode metric arrays, leading axis = episode (see :func:`episode_metrics`).
        series: Decimated time series (``t``: ``(S,)``; others ``(n, S, ...)``).
        fingerprints: One hash per episode of what the environment drew for it (policy-independent).
        episodes: What the environment drew per episode: ``obs0`` (first observation), ``plant`` (packed
            plant parameters) and ``current`` (current parameters), leading axis = episode.
        wall_time: Seconds spent (construction, simulation, metrics).
        steps: Control steps simulated (summed over episodes).
        tc: The predefined time ``Tc`` (s) of this run: the policy's own (:func:`policy_tc`), else the
            scenario's. It starts the "t ≥ Tc" window and ends the before-Tc saturation fraction; the report's
            bound and the figures' zoom use it too.
        tc_source: Where ``tc`` came from (``"policy M4 (tcs=7, tcr=7)"`` or ``"scenario"``).
    """

    spec: RunSpec
    label: str
    scenario: dict[str, Any]
    policy: dict[str, Any]
    seeds: list[int]
    windows: dict[str, float]
    window_roles: dict[str, str]
    metrics: dict[str, np.ndarray]
    series: dict[str, np.ndarray]
    fingerprints: list[str]
    wall_time: float
    steps: int
    episodes: dict[str, np.ndarray] = field(default_factory=dict)
    tc: float = math.nan
    tc_source: str = "scenario"

    @property
    def key(self) -> str:
        return self.spec.key

    @property
    def n_episodes(self) -> int:
        return len(self.seeds)

    def windowed(self, metric: str, role: str) -> np.ndarray:
        """Per-episode ``metric[<window>]`` of the window with ``role`` (``"whole"``, ``"tc"``, ``"ss"``); a window
        that starts after the end of a (shortened) run falls back to the whole run."""
        label = self.window_roles.get(role) or self.window_roles["whole"]
        return np.asarray(self.metrics[f"{metric}[{label}]"], dtype=float)


# --------------------------------------------------------------------------------------------------
# running: one policy instance per "stream", several runs stepped in lockstep
# --------------------------------------------------------------------------------------------------
def policy_tc(policy: Any, scenario_tc: float) -> tuple[float, str]:
    """The predefined time a policy runs with, and where it came from.

    A policy that states one (:class:`agents.base.PredefinedTimePolicy`: M3, M4 and a residual policy on them,
    see :meth:`agents.base.Controller.predefined_time`) runs with it; any other (M1, M2, policies trained from
    scratch, user classes) with the scenario's ``Tc``.
    """
    tc = policy.predefined_time() if isinstance(policy, PredefinedTimePolicy) else None
    if tc is None:
        return float(scenario_tc), "scenario"
    return float(tc), policy.predefined_time_source()


def default_decimation(dt: float, rate: float = DEFAULT_STORE_RATE) -> int:
    return max(1, int(round(1.0 / (rate * dt))))


def _fingerprint(parts: Sequence[np.ndarray | None], i: int) -> str:
    h = hashlib.sha1()
    for p in parts:
        if p is not None:
            h.update(np.ascontiguousarray(np.asarray(p)[i], dtype=float).tobytes())
    return h.hexdigest()[:16]


def policy_view(env: Any) -> str | None:
    """What a named controller reads from ``env`` (``agents.base.ENV_ATTRIBUTES``), as a comparable string.

    Two environments with the same view get identical controllers from ``agents.make_policy``, so one
    instance can serve both (its per-environment state is per row).
    """
    try:
        from agents.base import env_parameters
    except ImportError:
        return None
    try:
        params = env_parameters(env)
    except ValueError:
        return None
    return json.dumps(jsonable(params), sort_keys=True)


def _spec_identity(spec: RunSpec) -> str:
    return json.dumps(jsonable(spec.policy), sort_keys=True)


class _Member:
    """One run's environment, its batch of episodes and its full-rate records."""

    def __init__(self, spec: RunSpec, seeds: list[int]) -> None:
        from rov_gym import ROVTrackVectorEnv

        self.t_start = time.perf_counter()
        self.spec, self.seeds = spec, seeds
        self.n = n = len(seeds)
        self.env = env = ROVTrackVectorEnv(n, spec.scenario, autoreset_mode="disabled", **dict(spec.overrides))
        self.sc = sc = env.scenario
        self.T, self.dt = T, _ = env.n_steps, env.dt
        self.d = spec.decimate or default_decimation(env.dt)
        self.noisy = sc.randomization is not None and sc.randomization.has_noise
        self.eta = np.empty((n, T + 1, 6))
        self.eta_d = np.empty((n, T + 1, 6))
        self.tau_req = np.empty((n, T + 1, 6))
        self.tau_app = np.empty((n, T + 1, 6))
        self.sat = np.zeros((n, T + 1), dtype=bool)
        self.sel = np.arange(0, T + 1, self.d)
        self.noise = np.zeros((n, self.sel.size, 12)) if self.noisy else None
        self.done = np.zeros(n, dtype=bool)
        self.diverged = np.zeros(n, dtype=bool)
        self.pitch = np.zeros(n, dtype=bool)
        self.t_end = np.full(n, T * env.dt)
        self.steps_done = 0

    def reset(self) -> np.ndarray:
        env = self.env
        obs, info = env.reset(seed=self.seeds)
        params = env.episode_parameters() if hasattr(env, "episode_parameters") else None
        self.obs0 = obs.copy()
        self.plant = None if params is None else params["plant"]
        self.current = None if params is None else params["current"]
        self.eta[:, 0] = info["eta"]
        self.eta_d[:, 0] = info["eta_d"]
        self.tau_app[:, 0] = info["tau_applied"]
        if self.noisy:
            self.noise[:, 0] = obs[:, :12] - np.concatenate([info["eta"], info["nu"]], axis=1)
        return obs

    def step(self, k: int, action: np.ndarray) -> np.ndarray:
        obs, _, terminated, truncated, info = self.env.step(action)
        self.tau_req[:, k] = info["tau_request"]
        self.sat[:, k] = info["saturated"]
        self.eta[:, k + 1] = info["eta"]
        self.eta_d[:, k + 1] = info["eta_d"]
        self.tau_app[:, k + 1] = info["tau_applied"]
        if self.noisy and (k + 1) % self.d == 0:
            self.noise[:, (k + 1) // self.d] = obs[:, :12] - np.concatenate([info["eta"], info["nu"]], axis=1)
        self.steps_done = k + 1
        if terminated.any() or truncated.any():
            new_div = terminated & ~self.done
            if new_div.any():
                self.diverged |= new_div
                self.pitch |= new_div & np.asarray(info["pitch_singular"], dtype=bool)
                self.t_end[new_div] = (k + 1) * self.dt
            self.done |= terminated | truncated
        return obs

    def finish(self, policy: dict[str, Any], label: str, tc: tuple[float, str]) -> RunResult:
        spec, sc, T, n = self.spec, self.sc, self.T, self.n
        tc_value, tc_source = tc
        last = self.steps_done  # rows 0..last of the states, 0..last-1 of the requests are recorded
        if last < T:  # every episode ended early (diverged): hold the last sample so that arrays stay finite
            for arr in (self.eta, self.eta_d, self.tau_app):
                arr[:, last + 1:] = arr[:, last:last + 1]
            self.sat[:, last:] = False
        self.tau_req[:, last:] = self.tau_req[:, last - 1:last]
        t = np.arange(T + 1) * self.dt
        e = m.tracking_error(self.eta, self.eta_d)
        windows, roles = m.metric_windows(sc.duration, tc_value, sc.t_ss if spec.t_ss is None else spec.t_ss,
                                        spec.extra_windows)
        met = m.episode_metrics(t, e, self.tau_req, self.tau_app, self.sat, windows, spec.rel_band, spec.abs_band)
        # a diverged episode has no meaningful tracking metrics: NaN them (the flags and times say why)
        if self.diverged.any():
            for key, arr in met.items():
                arr = np.asarray(arr, dtype=float)
                arr[self.diverged] = np.nan
                met[key] = arr
        before_tc = t[:-1] < tc_value - 1e-9
        met["saturated_fraction_before_tc"] = (self.sat[:, :-1][:, before_tc].mean(axis=1) if before_tc.any()
                                               else np.full(n, np.nan))
        if self.diverged.any():
            met["saturated_fraction_before_tc"][self.diverged] = np.nan
        met["diverged"] = self.diverged
        met["pitch_singular"] = self.pitch
        met["t_end"] = self.t_end
        sel = self.sel
        series = {
            "t": t[sel],
            "eta": self.eta[:, sel].astype(np.float32),
            "eta_d": self.eta_d[:, sel].astype(np.float32),
            "error": e[:, sel].astype(np.float32),
            "tau_request": self.tau_req[:, sel].astype(np.float32),
            "tau_applied": self.tau_app[:, sel].astype(np.float32),
            "saturated": np.logical_or.reduceat(self.sat, sel, axis=1),  # anywhere in [t_k, t_k + d dt)
        }
        if self.noisy:
            series["noise"] = self.noise.astype(np.float32)
        # The noise samples are obs - state, exact only to rounding (~1e-16 |state|): they are compared with a
        # tolerance by check_identical_episodes, not hashed.
        fps = [_fingerprint([self.obs0, self.plant, self.current], i) for i in range(n)]
        self.env.close()
        return RunResult(spec=spec, label=label, scenario=sc.as_dict(), policy=policy, seeds=list(self.seeds),
                         windows=windows, window_roles=roles, metrics=met, series=series, fingerprints=fps,
                         wall_time=time.perf_counter() - self.t_start, steps=int(self.steps_done * n),
                         episodes={k: v for k, v in (("obs0", self.obs0), ("plant", self.plant),
                                                     ("current", self.current)) if v is not None},
                         tc=tc_value, tc_source=tc_source)


def _run_lockstep(parts: Sequence[tuple[RunSpec, list[int]]], progress: Callable[[int], None] | None,
                  share: bool = True) -> list[RunResult]:
    """Run several (spec, seeds) parts in lockstep; parts with the same policy spec and the same
    :func:`policy_view` of their environment share one policy instance (one ``predict`` per step)."""
    members = [_Member(spec, seeds) for spec, seeds in parts]
    T = members[0].T
    if any(mem.T != T for mem in members):
        raise ValueError("runs stepped in lockstep must have the same number of steps")
    # streams: one resolved policy and the members it drives
    streams: list[tuple[Any, list[int]]] = []
    index: dict[tuple[str, str], int] = {}
    for i, mem in enumerate(members):
        rp = None
        view = policy_view(mem.env) if share else None
        key = (_spec_identity(mem.spec), view) if view is not None else None
        if key is not None and key in index:
            streams[index[key]][1].append(i)
            continue
        rp = resolve_policy(mem.spec.policy, mem.env)
        if key is not None and rp.kind == "named":
            index[key] = len(streams)
        streams.append((rp, [i]))
    obs = [mem.reset() for mem in members]
    plans = []
    for rp, idx in streams:
        sizes = [members[i].n for i in idx]
        bounds = np.concatenate([[0], np.cumsum(sizes)])
        n_rows = int(bounds[-1])
        plans.append((rp, idx, [slice(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:], strict=True)],
                      n_rows, [None], [np.ones(n_rows, dtype=bool)], np.zeros(n_rows, dtype=bool)))
    total_rows = sum(mem.n for mem in members)
    last_report = 0
    for k in range(T):
        for rp, idx, slices, n_rows, state, start, no_start in plans:
            o = obs[idx[0]] if len(idx) == 1 else np.concatenate([obs[i] for i in idx])
            action, state[0] = rp.predict(o, state=state[0], episode_start=start[0], deterministic=True)
            start[0] = no_start
            action = np.asarray(action, dtype=float).reshape(n_rows, 6)
            for i, sl in zip(idx, slices, strict=True):
                obs[i] = members[i].step(k, action[sl])
        if progress is not None and k + 1 - last_report >= PROGRESS_EVERY:
            progress((k + 1 - last_report) * total_rows)
            last_report = k + 1
        if all(mem.done.all() for mem in members):
            break
    steps = members[0].steps_done
    if progress is not None and steps > last_report:
        progress((steps - last_report) * total_rows)
    results: list[RunResult | None] = [None] * len(members)
    for rp, idx in streams:
        for i in idx:
            results[i] = members[i].finish(rp.describe(), members[i].spec.label or rp.label,
                                           policy_tc(rp.policy, members[i].sc.tc))
    return results  # type: ignore[return-value]


def _batches(spec: RunSpec) -> list[list[int]]:
    """The spec's seeds split into batches that fit :data:`MEMORY_BUDGET`."""
    seeds = [int(s) for s in spec.seeds]
    if not seeds:
        raise ValueError(f"{spec.key}: a run needs at least one seed")
    size = max(1, int(MEMORY_BUDGET // episode_record_bytes(spec.built_scenario.n_steps)))
    return [seeds[i:i + size] for i in range(0, len(seeds), size)]


def episode_record_bytes(n_steps: int) -> int:
    """Memory of one episode's full-rate records (four ``(T+1, 6)`` float arrays and two flag rows); an episode
    whose records alone exceed ``rov_gym.validation.MAX_ALLOCATION_BYTES`` is refused here, before anything is
    allocated (the batches keep several episodes within :data:`MEMORY_BUDGET`)."""
    size = 4 * (n_steps + 1) * 6 * 8 + 2 * (n_steps + 1)
    validation.check_size(f"an episode of {n_steps} control steps", size, validation.MAX_ALLOCATION_BYTES,
                          "bytes of full-rate records", "shorten duration or raise dt (the metrics use every step)")
    return size


def merge_parts(parts: Sequence[RunResult]) -> RunResult:
    """One result from the batches of one run, in order (written into the first part)."""
    res = parts[0]
    if len(parts) > 1:
        res.seeds = [s for p in parts for s in p.seeds]
        res.metrics = {k: np.concatenate([p.metrics[k] for p in parts]) for k in res.metrics}
        res.series = {k: (v if k == "t" else np.concatenate([p.series[k] for p in parts]))
                      for k, v in res.series.items()}
        res.fingerprints = [f for p in parts for f in p.fingerprints]
        res.episodes = {k: np.concatenate([p.episodes[k] for p in parts]) for k in res.episodes}
        res.steps = sum(p.steps for p in parts)
        res.wall_time = sum(p.wall_time for p in parts)
    return res


def run_group(specs: Sequence[RunSpec], progress: Callable[[int], None] | None = None,
              share: bool = True) -> list[RunResult]:
    """Run specs with equal step counts in lockstep (see :func:`_run_lockstep`); results in order."""
    t0 = time.perf_counter()
    batches = [_batches(s) for s in specs]
    out: list[list[RunResult]] = [[] for _ in specs]
    for b in range(max(len(x) for x in batches)):
        todo = [(i, specs[i], batches[i][b]) for i in range(len(specs)) if b < len(batches[i])]
        for (i, _, _), res in zip(todo, _run_lockstep([(s, seeds) for _, s, seeds in todo], progress, share),
                                  strict=True):
            out[i].append(res)
    results = [merge_parts(parts) for parts in out]
    if len(specs) == 1:
        results[0].wall_time = time.perf_counter() - t0
    return results


def run(spec: RunSpec, progress: Callable[[int], None] | None = None) -> RunResult:
    """Run ``spec`` over all its seeds (batched within :data:`MEMORY_BUDGET`) and measure it."""
    return run_group([spec], progress)[0]


# --------------------------------------------------------------------------------------------------
# grouping runs
# --------------------------------------------------------------------------------------------------
def _view_proxy(spec: RunSpec) -> str:
    """What determines :func:`policy_view` of a spec's environment, from the scenario alone (no env built)."""
    sc = spec.built_scenario
    box = sc.wrench_limit if sc.actuator == "ideal" else None
    return json.dumps(jsonable([sc.vehicle, sc.actuator, box, sc.dt, sc.tc]))


def plan_groups(specs: Sequence[RunSpec], share: bool = True) -> list[list[int]]:
    """Indices of the specs to run together in lockstep with one policy instance: the same policy spec,
    the same number of steps and the same controller view of the environment (vehicle, actuator box,
    dt, Tc). :func:`_run_lockstep` checks the view again on the built environments. Without ``share``
    every spec is its own group.
    """
    if not share:
        return [[i] for i in range(len(specs))]
    groups_: dict[tuple[str, int, str], list[int]] = {}
    for i, s in enumerate(specs):
        n_steps = s.built_scenario.n_steps
        groups_.setdefault((_spec_identity(s), n_steps, _view_proxy(s)), []).append(i)
    return list(groups_.values())


class RunError(RuntimeError):
    """A run failed (the message names the run)."""


def check_identical_episodes(results: Sequence[RunResult]) -> dict[str, Any]:
    """Whether runs over the same scenario variant and seeds saw the same episodes (same fingerprints).

    Returns ``{"groups": {variant key: bool}, "all": bool}``.
    """
    groups: dict[str, list[RunResult]] = {}
    for r in results:
        groups.setdefault(f"{r.spec.experiment}/{r.spec.variant_name}|{r.seeds}", []).append(r)
    out = {}
    for key, rs in groups.items():
        same = all(r.fingerprints == rs[0].fingerprints for r in rs)
        if same and "noise" in rs[0].series:
            ref = rs[0].series["noise"]
            same = all(r.series.get("noise") is not None and r.series["noise"].shape == ref.shape
                       and np.allclose(r.series["noise"], ref, rtol=0.0, atol=1e-6) for r in rs)
        out[key.split("|")[0]] = bool(same)
    return {"groups": out, "all": all(out.values()) if out else True}
