"""Run a policy on a scenario over seeds and measure it (SPEC.md §6).

One :class:`RunSpec` is one (scenario variant, policy) pair over a list of seeds. :func:`run` builds a
native :class:`rov_gym.ROVTrackVectorEnv` with one environment per seed (autoreset disabled),
resets environment ``i`` with ``seeds[i]`` and steps the batch until every episode is truncated or
has diverged. Because every random draw of an episode (plant, current, initial pose, sensor
noise) comes from its seed, every policy run with the same seeds sees the same episodes; each
episode's *fingerprint* (a hash of its first observation, plant parameters, current and, in noisy
scenarios, its noise samples) lets the caller check it.

Metrics are computed at the full control rate; the stored time series are decimated.
:func:`run_many` runs several specs, in worker processes when ``workers > 1``, with one progress bar.

Sample alignment (control period ``dt``, ``T = n_steps``): sample ``k`` is time ``t_k = k dt``,
``k = 0..T``. ``eta[k]``, ``eta_d[k]`` are the true pose and the reference at ``t_k``;
``tau_request[k]`` is the request held over ``[t_k, t_k+1)`` (the last row repeats the one before);
``tau_applied[k]`` the applied wrench at ``t_k`` (zero at ``t_0``: thrusters start at rest);
``saturated[k]`` whether a thruster saturated over ``[t_k, t_k+1)``.
"""

from __future__ import annotations

import hashlib
import json
import math
import multiprocessing as mp
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from evaluate import metrics as m
from evaluate.policies import jsonable, resolve_policy

#: Memory allowed for the full-rate arrays of one batch of episodes (bytes); more seeds run in several batches.
MEMORY_BUDGET = 1.0e9
#: Default storage rate of the time series (Hz).
DEFAULT_STORE_RATE = 100.0
#: Steps between progress updates.
PROGRESS_EVERY = 1000

DOF = ("x", "y", "z", "phi", "theta", "psi")


@dataclass
class RunSpec:
    """One (scenario variant, policy) pair over seeds.

    Attributes:
        scenario: Scenario name (``rov_gym.available_scenarios()``).
        policy: Policy spec for :func:`evaluate.policies.resolve_policy` (string or dict).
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

    @property
    def key(self) -> str:
        return self.spec.key

    @property
    def n_episodes(self) -> int:
        return len(self.seeds)


# --------------------------------------------------------------------------------------------------
# metrics of recorded full-rate arrays
# --------------------------------------------------------------------------------------------------
def tracking_error(eta: np.ndarray, eta_d: np.ndarray) -> np.ndarray:
    """``e = eta - eta_d`` with the angle errors as smallest signed angles (SPEC §1)."""
    e = np.asarray(eta, dtype=float) - np.asarray(eta_d, dtype=float)
    e[..., 3:] = (e[..., 3:] + np.pi) % (2.0 * np.pi) - np.pi
    return e


def metric_windows(duration: float, tc: float, t_ss: float,
                   extra: Sequence[float] = ()) -> tuple[dict[str, float], dict[str, str]]:
    """RMSE windows (``label -> t_start``) and their roles (``"whole"``, ``"tc"``, ``"ss"``, ``"extra<i>"`` -> label).

    Windows are the whole run, ``t >= Tc``, ``t >= t_ss`` and the extras; one that starts at or after
    the end of the run is left out (with its role). Two roles may share a window (``Tc == t_ss``).
    """
    starts = {"whole": 0.0, "tc": float(tc), "ss": float(t_ss)}
    starts.update({f"extra{i}": float(s) for i, s in enumerate(extra)})
    windows: dict[str, float] = {}
    roles: dict[str, str] = {}
    for role, s in starts.items():
        if s == 0.0 or s < duration * (1.0 - 1e-9):
            label = m.window_label(s)
            windows.setdefault(label, s)
            roles[role] = label
    return windows, roles


def episode_metrics(t: np.ndarray, e: np.ndarray, tau_request: np.ndarray, tau_applied: np.ndarray,
                    saturated: np.ndarray, windows: Mapping[str, float], rel_band: float = 0.02,
                    abs_band: float = 1e-3) -> dict[str, np.ndarray]:
    """Every SPEC §6 metric of a batch of full-rate records (alignment in the module docstring).

    Args:
        t: ``(T+1,)`` sample times. e: ``(n, T+1, 6)`` tracking error (angles wrapped).
        tau_request: ``(n, T+1, 6)`` (the last row is not a control interval and is ignored).
        tau_applied: ``(n, T+1, 6)``. saturated: ``(n, T+1)`` (the last entry is ignored).

    Returns:
        ``rmse[<window>]`` ``(n, 6)`` per window; ``rmse_position[<window>]``, ``rmse_attitude[<window>]``
        ``(n,)`` (root of the summed per-DOF mean squares of x, y, z / phi, theta, psi);
        ``first_entry``, ``settling`` ``(n, 6)`` and ``settling_max`` ``(n,)``;
        ``effort`` ``(n,)`` = ``∫ ||tau_request||² dt``, ``effort_per_dof`` ``(n, 6)``, ``effort_applied`` ``(n,)``;
        ``chattering`` ``(n, 6)`` (total variation of the request), ``chattering_total`` ``(n,)``,
        ``chattering_applied_total`` ``(n,)``; ``max_abs_tau``, ``max_abs_tau_applied`` ``(n, 6)``;
        ``saturated_fraction`` ``(n,)``.
    """
    out: dict[str, np.ndarray] = {}
    for label, start in windows.items():
        r = m.rmse(e, t, start)
        out[f"rmse[{label}]"] = r
        out[f"rmse_position[{label}]"] = np.sqrt(np.sum(r[..., :3] ** 2, axis=-1))
        out[f"rmse_attitude[{label}]"] = np.sqrt(np.sum(r[..., 3:] ** 2, axis=-1))
    first, settle = m.convergence_times(e, t, rel_band=rel_band, abs_band=abs_band)
    out["first_entry"] = first
    out["settling"] = settle
    out["settling_max"] = np.max(settle, axis=-1)  # NaN if any DOF never settles
    tr = tau_request[..., :-1, :]
    out["effort_per_dof"] = m.control_effort_per_dof(tau_request, t)  # ZOH: last row starts no interval
    out["effort"] = out["effort_per_dof"].sum(axis=-1)
    out["effort_applied"] = m.control_effort(tau_applied, t)
    out["chattering"] = m.chattering(tr)
    out["chattering_total"] = out["chattering"].sum(axis=-1)
    out["chattering_applied_total"] = m.chattering_total(tau_applied)
    out["max_abs_tau"] = m.max_abs(tr)
    out["max_abs_tau_applied"] = m.max_abs(tau_applied)
    out["saturated_fraction"] = m.saturated_fraction(saturated[..., :-1])
    return out


# --------------------------------------------------------------------------------------------------
# running: one policy instance per "stream", several runs stepped in lockstep
# --------------------------------------------------------------------------------------------------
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

    def finish(self, policy: dict[str, Any], label: str) -> RunResult:
        spec, sc, T, n = self.spec, self.sc, self.T, self.n
        last = self.steps_done  # rows 0..last of the states, 0..last-1 of the requests are recorded
        if last < T:  # every episode ended early (diverged): hold the last sample so that arrays stay finite
            for arr in (self.eta, self.eta_d, self.tau_app):
                arr[:, last + 1:] = arr[:, last:last + 1]
            self.sat[:, last:] = False
        self.tau_req[:, last:] = self.tau_req[:, last - 1:last]
        t = np.arange(T + 1) * self.dt
        e = tracking_error(self.eta, self.eta_d)
        windows, roles = metric_windows(sc.duration, sc.tc, sc.t_ss if spec.t_ss is None else spec.t_ss,
                                        spec.extra_windows)
        met = episode_metrics(t, e, self.tau_req, self.tau_app, self.sat, windows, spec.rel_band, spec.abs_band)
        # a diverged episode has no meaningful tracking metrics: NaN them (the flags and times say why)
        if self.diverged.any():
            for key, arr in met.items():
                arr = np.asarray(arr, dtype=float)
                arr[self.diverged] = np.nan
                met[key] = arr
        before_tc = t[:-1] < float(sc.tc) - 1e-9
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
                                                     ("current", self.current)) if v is not None})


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
            results[i] = members[i].finish(rp.describe(), members[i].spec.label or rp.label)
    return results  # type: ignore[return-value]


def _batches(spec: RunSpec) -> list[list[int]]:
    """The spec's seeds split into batches that fit :data:`MEMORY_BUDGET`."""
    from rov_gym import get_scenario

    seeds = [int(s) for s in spec.seeds]
    if not seeds:
        raise ValueError(f"{spec.key}: a run needs at least one seed")
    n_steps = get_scenario(spec.scenario, **dict(spec.overrides)).n_steps
    per_episode = 4 * (n_steps + 1) * 6 * 8 + 2 * (n_steps + 1)
    size = max(1, int(MEMORY_BUDGET // per_episode))
    return [seeds[i:i + size] for i in range(0, len(seeds), size)]


def _merge(parts: Sequence[RunResult]) -> RunResult:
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
    results = [_merge(parts) for parts in out]
    if len(specs) == 1:
        results[0].wall_time = time.perf_counter() - t0
    return results


def run(spec: RunSpec, progress: Callable[[int], None] | None = None) -> RunResult:
    """Run ``spec`` over all its seeds (batched within :data:`MEMORY_BUDGET`) and measure it."""
    return run_group([spec], progress)[0]


# --------------------------------------------------------------------------------------------------
# many runs: grouped, in parallel, one progress bar
# --------------------------------------------------------------------------------------------------
_COUNTER: Any = None


def _init_worker(counter: Any) -> None:
    global _COUNTER
    _COUNTER = counter


def _count(n: int) -> None:
    with _COUNTER.get_lock():
        _COUNTER.value += n


def _worker(specs: list[RunSpec], share: bool) -> tuple[list[RunResult] | None, str | None]:
    try:
        return run_group(specs, progress=_count, share=share), None
    except Exception as exc:  # noqa: BLE001 - reported by the parent with the runs' keys
        keys = ", ".join(s.key for s in specs)
        return None, f"{keys}: {type(exc).__name__}: {exc}\n{traceback.format_exc()}"


def expected_steps(spec: RunSpec) -> int:
    from rov_gym import get_scenario

    return get_scenario(spec.scenario, **dict(spec.overrides)).n_steps * len(spec.seeds)


def _view_proxy(spec: RunSpec) -> str:
    """What determines :func:`policy_view` of a spec's environment, from the scenario alone (no env built)."""
    from rov_gym import get_scenario

    sc = get_scenario(spec.scenario, **dict(spec.overrides))
    box = sc.wrench_limit if sc.actuator == "ideal" else None
    return json.dumps(jsonable([sc.vehicle, sc.actuator, box, sc.dt, sc.tc]))


def plan_groups(specs: Sequence[RunSpec], share: bool = True) -> list[list[int]]:
    """Indices of the specs to run together in lockstep with one policy instance: the same policy spec,
    the same number of steps and the same controller view of the environment (vehicle, actuator box,
    dt, Tc). :func:`_run_lockstep` checks the view again on the built environments. Without ``share``
    every spec is its own group.
    """
    from rov_gym import get_scenario

    if not share:
        return [[i] for i in range(len(specs))]
    groups_: dict[tuple[str, int, str], list[int]] = {}
    for i, s in enumerate(specs):
        n_steps = get_scenario(s.scenario, **dict(s.overrides)).n_steps
        groups_.setdefault((_spec_identity(s), n_steps, _view_proxy(s)), []).append(i)
    return list(groups_.values())


class RunError(RuntimeError):
    """A run failed (the message names the run)."""


def run_many(specs: Sequence[RunSpec], workers: int = 1, progress: bool = True, desc: str = "evaluate",
             share: bool = True) -> list[RunResult]:
    """Run every spec; results in the order of ``specs``.

    Specs with the same policy spec and step count are grouped (:func:`plan_groups`); ``workers > 1``
    runs the groups in that many spawned processes, longest first; one tqdm bar counts the control
    steps of all of them.
    """
    from tqdm.auto import tqdm

    specs = list(specs)
    plan = plan_groups(specs, share)
    total = sum(expected_steps(s) for s in specs)
    # a group costs about one predict call per step (rows are cheap) plus an environment step per run
    cost = [max(expected_steps(specs[i]) / max(len(specs[i].seeds), 1) for i in g) * (1 + 0.1 * len(g))
            for g in plan]
    bar = tqdm(total=total, desc=desc, unit="step", unit_scale=True, disable=not progress, smoothing=0.1,
               dynamic_ncols=True)
    results: list[RunResult | None] = [None] * len(specs)
    try:
        if workers <= 1 or len(plan) == 1:
            for g in plan:
                bar.set_postfix_str(specs[g[0]].key, refresh=False)
                for i, res in zip(g, run_group([specs[i] for i in g], progress=bar.update, share=share),
                                  strict=True):
                    results[i] = res
        else:
            ctx = mp.get_context("spawn")
            counter = ctx.Value("q", 0)
            order = sorted(range(len(plan)), key=lambda j: -cost[j])
            with ctx.Pool(min(workers, len(plan)), initializer=_init_worker, initargs=(counter,)) as pool:
                pending = {j: pool.apply_async(_worker, ([specs[i] for i in plan[j]], share)) for j in order}
                shown = 0
                while pending:
                    time.sleep(0.2)
                    for j in [j for j, r in pending.items() if r.ready()]:
                        res, err = pending.pop(j).get()
                        if err is not None:
                            pool.terminate()
                            raise RunError(err)
                        for i, r in zip(plan[j], res, strict=True):
                            results[i] = r
                    value = counter.value
                    bar.update(value - shown)
                    shown = value
    finally:
        bar.close()
    return [r for r in results if r is not None]


def summarize_metric(values: np.ndarray) -> dict[str, np.ndarray]:
    """Mean, std (ddof 1), worst (max) and n over episodes, ignoring diverged (NaN) episodes.

    ``n`` counts the finite episodes; an entry with none is NaN.
    """
    v = np.asarray(values, dtype=float)
    finite = np.isfinite(v)
    n = finite.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(n > 0, np.nansum(np.where(finite, v, 0.0), axis=0) / np.maximum(n, 1), np.nan)
        dev = np.where(finite, v - mean, 0.0)
        std = np.where(n > 1, np.sqrt(np.sum(dev**2, axis=0) / np.maximum(n - 1, 1)), 0.0)
        std = np.where(n > 0, std, np.nan)
        worst = np.where(n > 0, np.max(np.where(finite, v, -np.inf), axis=0), np.nan)
    return {"mean": mean, "std": std, "worst": worst, "n": n}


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


def finite_or_none(x: float) -> float | None:
    return float(x) if x is not None and math.isfinite(float(x)) else None
