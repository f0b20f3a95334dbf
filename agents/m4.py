"""M4: the paper's predefined-time SMC with an adaptive fuzzy logic system (docs/model.md#m4, Vo et al. 2025 §4).

With ``ell`` of Lemma 1 (:func:`agents.predefined_time.ell`), for each DOF:

* Surface (eq. 17): ``s = e1_dot + (pi ell / Tcs)(sigma1 e1 + sigma21 sig(e1)^(2 - alpha) + sigma3 sig(e1)^alpha)``.
  On ``s = 0`` the error reaches zero before ``T*(Tcs)`` (Theorem 1).
* ``P = (pi ell / Tcs)(sigma1 e1_dot + sigma21 (2 - alpha) |e1|^(1 - alpha) ⊙ e1_dot)`` (eq. 19); the singular
  part ``Q = (pi ell / Tcs) sigma3 alpha |e1|^(alpha - 1) ⊙ e1_dot`` is **not** computed: the fuzzy
  system absorbs it with ``-Xi Delta``.
* Control (eq. 27): ``tau = C_o nu + D_o nu + M_o J^{-1} (eta_d_ddot - J_dot nu - What^T Psi(x) - P - tau_r)``,
  ``tau_r = (pi ell / Tcr)(sigma1 s + sigma22 sig(s)^(2 - alpha) + sigma3 sig(s)^alpha) + (phibar + chi) ⊙ sign(s)``,
  so that ``s_dot = Wtilde^T Psi + phi - tau_r`` (eq. 28).
* Adaptive law: ``What_i_dot = gamma_i s_i Psi(x)``, integrated here with forward Euler at the
  control period ``dt`` (one step per :meth:`PredefinedTimeFuzzySMC.compute_wrench` call), per environment.
* Fuzzy system: input ``x = [e1; e1_dot]`` (12 values), 5 Gaussian sets per input with centres
  ``(-pi/6, -pi/12, 0, pi/12, pi/6)`` and width ``pi/24``, ``mu(u) = exp(-((u - c) / width)^2)``.
  Rule ``j`` takes set ``j`` on every input (``rules="joint"``, ``k = 5``), and
  ``Psi_j = prod_i mu_j(x_i) / sum_j prod_i mu_j(x_i)``, computed in the log domain (log-sum-exp):
  the plain product underflows to 0/0 for errors of a metre.

Decisions (docs/model.md, D6–D9), each an option:

* ``sigma21_variant``: ``"proof"`` (default) takes ``sigma21 = sigma22 = sigma2 n^((1 - alpha)/2)`` (n = 6), the
  gain the power-mean step of the paper's proof needs; ``"printed"`` takes the printed
  ``sigma2 n^((alpha - 1)/2)``, under which one DOF's worst-case sliding time exceeds ``T*(Tcs)``.
* ``tcs`` / ``tcr``: sliding-phase and reaching-phase times (default: both the environment's ``tc``);
  the whole loop's bound is ``T*(Tcs) + T*(Tcr)`` (:meth:`PredefinedTimeFuzzySMC.settling_time_bound`).
* ``rules``: ``"joint"`` (the paper's 5 rules) or ``"per_dof"`` (a 5 x 5 grid of 25 rules per DOF on
  the inputs ``(e1_i, e1_dot_i)``).
* ``switching``: ``"sign"`` (the paper's) or ``"boundary_layer"`` (``sat(s / boundary_width)``).

Online modulation (beyond the paper; what ``M4+RL`` acts on, :mod:`agents.residual_features`):
:meth:`PredefinedTimeFuzzySMC.set_modulation` takes per-environment, per-DOF multipliers of M4's own parameters,
``(n, 4, 6)`` in the order of :data:`MODULATION_NAMES`: the adaptation-rate scale (``gamma_i -> g_i gamma_i``), an
added leakage (``leakage_i -> leakage_i + l_i``), the surface-gain scale (``pi ell / Tcs`` of eq. 17 and of ``P``
times ``c_i``) and the reaching-gain scale (``pi ell / Tcr`` of eq. 27c times ``r_i``). They hold for every
following control step until set again. Without them (the default, ``None``) M4 is the paper's law; the identity
multipliers :data:`MODULATION_IDENTITY` give the same actions and weights bit for bit (tested).

Theorem 3 holds only while the fuzzy approximation error stays below ``chi``; the restoring moments
of a vehicle with a CG offset are not in the nominal model, so M4's rotational errors converge
later on ``bluerov2`` than on ``bluerov2_cg0``. Even with ``Delta = 0`` the adaptive law integrates
``gamma s Psi`` while ``s`` is large in the reaching phase; the wound-up weights then hold ``s`` away
from 0 and leave a slowly decaying tail (measured in ``tests/test_controllers.py``: inside the 2 %
band by 2.3 s, but 0.5 % of the initial error left at ``T*(Tcs) + T*(Tcr)``, against 5e-10 m with
``gamma = 0``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from agents import _kernels
from agents._kernels import MODULATION_IDENTITY, MODULATION_NAMES
from agents.base import Controller, as_gain, check_switching, pack_law, sig, switching_function, warn_reallocation
from agents.predefined_time import ell, m4_bound, settling_time, settling_time_bound, validate_lemma1
from rov_gym import validation

#: Centres of the paper's five Gaussian fuzzy sets (rad or rad/s, also used for m and m/s).
DEFAULT_CENTRES = (-math.pi / 6.0, -math.pi / 12.0, 0.0, math.pi / 12.0, math.pi / 6.0)
#: Width of the paper's Gaussian sets.
DEFAULT_WIDTH = math.pi / 24.0
SIGMA21_VARIANTS = ("proof", "printed")
RULE_STRUCTURES = ("joint", "per_dof")
N_DOF = 6


# The fuzzy functions put the set / rule axis FIRST: NumPy reduces over a short trailing axis slowly
# (one inner loop per row), over a leading axis quickly (whole rows at a time).


def log_memberships(u: np.ndarray, centres: np.ndarray, width: float) -> np.ndarray:
    """``log mu_j(u) = -((u - c_j) / width)^2`` for every set ``j``; ``u (...) -> (n_sets, ...)``."""
    u = np.asarray(u, dtype=float)
    z = (u[None] - centres.reshape((-1,) + (1,) * u.ndim)) / width
    return -(z * z)


def normalized_basis(log_firing: np.ndarray) -> np.ndarray:
    """``Psi_j = exp(L_j) / sum_j exp(L_j)`` over the first (rule) axis, by log-sum-exp (never 0/0)."""
    w = np.exp(log_firing - np.max(log_firing, axis=0))
    return w / np.sum(w, axis=0)


def joint_log_firing(x: np.ndarray, centres: np.ndarray, width: float) -> np.ndarray:
    """``log prod_i mu_j(x_i) = sum_i log mu_j(x_i)`` of every joint rule ``j``; ``x (n, m) -> (k, n)``."""
    return np.sum(log_memberships(x, centres, width), axis=-1)


def joint_fuzzy_basis(x: np.ndarray, centres: np.ndarray, width: float) -> np.ndarray:
    """The paper's basis: rule ``j`` takes set ``j`` on every input; ``x (n, m) -> Psi (k, n)``.

    ``Psi_j = softmax_j(sum_i log mu_j(x_i))``. Expanding the square,
    ``sum_i log mu_j(x_i) = -(sum_i x_i^2 - 2 c_j sum_i x_i + m c_j^2) / width^2``, and the first term is
    the same for every rule, so it cancels in the normalisation: the joint basis depends on the
    inputs only through their sum. It is computed that way, ``O(n k)`` instead of ``O(n m k)``
    (equal to :func:`joint_log_firing` + :func:`normalized_basis`, tested).
    """
    x = np.asarray(x, dtype=float)
    total = x @ np.ones(x.shape[-1])  # (n,)
    c = centres[:, None]
    return normalized_basis((2.0 * c * total - x.shape[-1] * c * c) / (width * width))


def per_dof_fuzzy_basis(e1: np.ndarray, e1_dot: np.ndarray, centres: np.ndarray, width: float) -> np.ndarray:
    """A grid of ``k = n_sets^2`` rules per DOF on ``(e1_i, e1_dot_i)``; ``(n, 6), (n, 6) -> Psi (k, n, 6)``.

    Rule ``(a, b)`` fires ``mu_a(e1_i) mu_b(e1_dot_i)`` (rules ordered with ``b`` fastest). The
    log-sum-exp over the grid is the sum of the two inputs' log-sum-exps, so the normalised grid
    is the outer product of the two normalised memberships (exact, tested against the grid).
    """
    psi_e = normalized_basis(log_memberships(e1, centres, width))  # (m, n, 6)
    psi_d = normalized_basis(log_memberships(e1_dot, centres, width))  # (m, n, 6)
    return (psi_e[:, None] * psi_d[None, :]).reshape((-1,) + psi_e.shape[1:])


class PredefinedTimeFuzzySMC(Controller):
    """M4, predefined-time SMC + adaptive fuzzy logic system (the paper's proposed controller).

    Args:
        vehicle, dt, tc, action_scale, include_restoring: See :class:`agents.base.Controller`.
            ``dt`` is the Euler step of the adaptive law; ``tc`` the default of ``tcs`` and ``tcr``.
        alpha, sigma1, sigma2, sigma3: Lemma 1's parameters (``0 < alpha < 1``, ``sigma1 >= 0``,
            ``sigma2, sigma3 > 0``, ``sigma1^2 < 4 sigma2 sigma3``); Table 3: 0.8, 1, 1, 1.
        chi, phibar: Switching gains ``chi_i``, ``phibar_i`` (>= 0; Table 3: 0.0005 each), scalar or per DOF.
        gamma: Adaptation rates ``gamma_i`` (>= 0, 0 freezes the weights; Table 3: 1.6).
        tcs, tcr: Predefined times of the sliding and reaching phases (s); default ``tc``.
        sigma21_variant: ``"proof"`` (default) or ``"printed"``; sets ``sigma21 = sigma22``.
        rules: ``"joint"`` (5 rules, default) or ``"per_dof"`` (25 rules per DOF).
        switching, boundary_width: ``"sign"`` (default) or ``"boundary_layer"`` of a width (> 0).
        centres, width: The Gaussian sets (default the paper's five, width ``pi/24``).
        leakage: Sigma-modification of the adaptive law (>= 0; 0 = the paper's law), a variant beyond
            the paper against adaptation wind-up: ``What_dot = gamma (s Psi - leakage What)``.

    Attributes:
        ell: Lemma 1's ``ell``. sigma21: ``sigma21 = sigma22``. n_rules: ``k``.
        weights: ``What``, shape ``(n_envs, k, 6)`` (``None`` before the first call).
    """

    name = "M4"

    def __init__(self, vehicle: Any = None, *, alpha: float = 0.8, sigma1: float = 1.0, sigma2: float = 1.0,
                 sigma3: float = 1.0, chi: Any = 5e-4, phibar: Any = 5e-4, gamma: Any = 1.6,
                 tcs: float | None = None, tcr: float | None = None, sigma21_variant: str = "proof",
                 rules: str = "joint", switching: str = "sign", boundary_width: Any = 0.01,
                 centres: Any = DEFAULT_CENTRES, width: float = DEFAULT_WIDTH, leakage: Any = 0.0,
                 **base: Any) -> None:
        super().__init__(vehicle, **base)
        validate_lemma1(alpha, sigma1, sigma2, sigma3)
        self.leakage = as_gain(leakage, "leakage", strict=False)
        self.alpha, self.sigma1, self.sigma2, self.sigma3 = float(alpha), float(sigma1), float(sigma2), float(sigma3)
        self.tcs = self.tc if tcs is None else validation.real_number(tcs, "tcs")
        self.tcr = self.tc if tcr is None else validation.real_number(tcr, "tcr")
        validate_lemma1(tc=self.tcs, tc_name="tcs")
        validate_lemma1(tc=self.tcr, tc_name="tcr")
        self.chi = as_gain(chi, "chi", strict=False)
        self.phibar = as_gain(phibar, "phibar", strict=False)
        self.gamma = as_gain(gamma, "gamma", strict=False)
        if sigma21_variant not in SIGMA21_VARIANTS:
            raise ValueError(f"sigma21_variant must be one of {SIGMA21_VARIANTS}, got {sigma21_variant!r}")
        if rules not in RULE_STRUCTURES:
            raise ValueError(f"rules must be one of {RULE_STRUCTURES}, got {rules!r}")
        self.sigma21_variant = sigma21_variant
        self.rules = rules
        self.switching, self.boundary_width = check_switching(switching, boundary_width)
        c = validation.real_array(centres, "centres")
        if c.ndim != 1 or c.size < 2 or not np.all(np.isfinite(c)):
            raise ValueError(f"centres must be at least 2 finite values, got {centres!r}")
        width = validation.real_number(width, "width (of the Gaussian fuzzy sets)", minimum=0.0, strict_minimum=True)
        self.centres, self.width = c.copy(), width
        self.centres.setflags(write=False)
        self.ell = ell(self.alpha, self.sigma1, self.sigma2, self.sigma3)
        exponent = (1.0 - self.alpha) / 2.0 if sigma21_variant == "proof" else (self.alpha - 1.0) / 2.0
        self.sigma21 = self.sigma2 * N_DOF**exponent
        self.sigma22 = self.sigma21
        self.n_rules = c.size if rules == "joint" else c.size**2
        self._surface_gain = math.pi * self.ell / self.tcs
        self._reaching_gain = math.pi * self.ell / self.tcr
        self._weights: np.ndarray | None = None
        self._modulation: np.ndarray | None = None

    def config(self) -> dict[str, Any]:
        return {**super().config(), "alpha": self.alpha, "sigma1": self.sigma1, "sigma2": self.sigma2,
                "sigma3": self.sigma3, "chi": self.chi.tolist(), "phibar": self.phibar.tolist(),
                "gamma": self.gamma.tolist(), "tcs": self.tcs, "tcr": self.tcr,
                "sigma21_variant": self.sigma21_variant, "rules": self.rules, "switching": self.switching,
                "boundary_width": self.boundary_width.tolist(), "centres": self.centres.tolist(), "width": self.width,
                "leakage": self.leakage.tolist()}

    # ------------------------------------------------------------------ bounds
    def predefined_time(self) -> float:
        """``max(tcs, tcr)``: the earliest Tc by which both phases have ended."""
        return max(float(self.tcs), float(self.tcr))

    def predefined_time_source(self) -> str:
        return f"policy {self.name} (tcs={float(self.tcs):g}, tcr={float(self.tcr):g})"

    def settling_time_bound(self) -> float:
        """``T*(Tcs) + T*(Tcr)``: the bound on the whole loop (reaching, then sliding)."""
        return m4_bound(self.tcs, self.tcr, self.sigma1, self.sigma2, self.sigma3)

    def sliding_phase_bound(self) -> float:
        """``T*(Tcs)``: the sliding phase's worst case (Theorem 1)."""
        return settling_time_bound(self.tcs, self.sigma1, self.sigma2, self.sigma3)

    def reaching_phase_bound(self) -> float:
        """``T*(Tcr)``: the reaching phase's worst case (Theorem 3)."""
        return settling_time_bound(self.tcr, self.sigma1, self.sigma2, self.sigma3)

    def sliding_phase_time(self, e0: np.ndarray) -> np.ndarray:
        """Exact time for one DOF on ``s = 0`` to go from error ``e0`` to 0 (closed form, ``sigma21`` included)."""
        e0 = np.asarray(e0, dtype=float)
        return settling_time(e0 * e0, self.tcs, self.alpha, self.sigma1, self.sigma21, self.sigma3,
                             ell_value=self.ell)

    # ------------------------------------------------------------------ the law, one function per equation
    def surface(self, e1: np.ndarray, e1_dot: np.ndarray, gain: Any = None) -> np.ndarray:
        """Eq. 17: ``s = e1_dot + (pi ell / Tcs)(sigma1 e1 + sigma21 sig(e1)^(2-alpha) + sigma3 sig(e1)^alpha)``.

        ``gain`` replaces ``pi ell / Tcs`` (a modulated gain, broadcast against ``e1``).
        """
        a = self.alpha
        gain = self._surface_gain if gain is None else gain
        return e1_dot + gain * (self.sigma1 * e1 + self.sigma21 * sig(e1, 2.0 - a)
                                              + self.sigma3 * sig(e1, a))

    def sliding_phase_error_rate(self, e1: np.ndarray) -> np.ndarray:
        """Eq. 18, ``e1_dot`` on ``s = 0``.

        ``-(pi ell / Tcs)(sigma1 e1 + sigma21 sig(e1)^(2-alpha) + sigma3 sig(e1)^alpha)``.
        """
        e1 = np.asarray(e1, dtype=float)
        return -self.surface(e1, np.zeros_like(e1))

    def surface_rate_known_part(self, e1: np.ndarray, e1_dot: np.ndarray, gain: Any = None) -> np.ndarray:
        """Eq. 19's ``P = (pi ell / Tcs)(sigma1 e1_dot + sigma21 (2 - alpha) |e1|^(1-alpha) ⊙ e1_dot)``
        (``gain`` replaces ``pi ell / Tcs``)."""
        gain = self._surface_gain if gain is None else gain
        return gain * (self.sigma1 * e1_dot
                                     + self.sigma21 * (2.0 - self.alpha) * np.abs(e1) ** (1.0 - self.alpha) * e1_dot)

    def surface_rate_singular_part(self, e1: np.ndarray, e1_dot: np.ndarray) -> np.ndarray:
        """Eq. 19's ``Q = (pi ell / Tcs) sigma3 alpha |e1|^(alpha-1) ⊙ e1_dot``.

        Diagnostic only: not in the control (singular at ``e1 = 0``; the fuzzy system absorbs it).
        """
        with np.errstate(divide="ignore", invalid="ignore"):
            return self._surface_gain * self.sigma3 * self.alpha * np.abs(e1) ** (self.alpha - 1.0) * e1_dot

    def reaching_control(self, s: np.ndarray, gain: Any = None) -> np.ndarray:
        """Eq. 27c, the reaching control.

        ``tau_r = (pi ell / Tcr)(sigma1 s + sigma22 sig(s)^(2-alpha) + sigma3 sig(s)^alpha) + (phibar + chi) sign(s)``
        (``gain`` replaces ``pi ell / Tcr``).
        """
        a = self.alpha
        gain = self._reaching_gain if gain is None else gain
        smooth = gain * (self.sigma1 * s + self.sigma22 * sig(s, 2.0 - a) + self.sigma3 * sig(s, a))
        return smooth + (self.phibar + self.chi) * switching_function(s, self.switching, self.boundary_width)

    def fuzzy_basis(self, e1: np.ndarray, e1_dot: np.ndarray) -> np.ndarray:
        """``Psi(x)`` for ``x = [e1; e1_dot]``, shape ``(n, k, 6)`` (the joint basis is shared by the 6 DOF).

        Sums to 1 over ``k``. For ``rules="joint"`` a read-only broadcast view of an ``(n, k)`` array.
        """
        if self.rules == "joint":
            psi = joint_fuzzy_basis(np.concatenate([e1, e1_dot], axis=-1), self.centres, self.width)  # (k, n)
            psi = np.ascontiguousarray(psi.T)
            return np.broadcast_to(psi[:, :, None], psi.shape + (N_DOF,))
        return np.ascontiguousarray(np.moveaxis(per_dof_fuzzy_basis(e1, e1_dot, self.centres, self.width), 0, 1))

    @staticmethod
    def fuzzy_estimate(weights: np.ndarray, psi: np.ndarray) -> np.ndarray:
        """``What^T Psi``: column ``i`` of ``What`` against DOF ``i``'s basis; ``(n, k, 6), (n, k, 6) -> (n, 6)``."""
        return np.einsum("nki,nki->ni", weights, psi)

    # ------------------------------------------------------------------ state
    @property
    def weights(self) -> np.ndarray | None:
        """A copy of ``What`` ``(n_envs, k, 6)``, or ``None`` before the first call."""
        return None if self._weights is None else self._weights.copy()

    @weights.setter
    def weights(self, value: np.ndarray) -> None:
        w = np.array(value, dtype=float)
        if w.ndim != 3 or w.shape[1:] != (self.n_rules, N_DOF) or not np.all(np.isfinite(w)):
            raise ValueError(f"weights must be finite with shape (n_envs, {self.n_rules}, {N_DOF}), got {w.shape}")
        self._weights = w

    def _law_arguments(self) -> tuple:
        scalars = [self._surface_gain, self._reaching_gain, self.sigma1, self.sigma21, self.sigma22, self.sigma3,
                   self.alpha, self.width, float(np.any(self.leakage))]
        return pack_law(_kernels.LAW_M4, [self.phibar + self.chi, self.dt * self.gamma, self.leakage,
                                          self.boundary_width], scalars=scalars, centres=self.centres,
                        rules=_kernels.RULES_JOINT if self.rules == "joint" else _kernels.RULES_PER_DOF,
                        switching=self.switching)

    def _weights_for_kernel(self) -> np.ndarray:
        return self._weights

    # ------------------------------------------------------------------ online modulation
    @property
    def modulation(self) -> np.ndarray | None:
        """A copy of the multipliers set by :meth:`set_modulation` ``(n_envs, 4, 6)``, or ``None`` (the paper's law)."""
        return None if self._modulation is None else self._modulation.copy()

    def set_modulation(self, modulation: np.ndarray | None) -> None:
        """Per-environment, per-DOF multipliers of M4's parameters for the following control steps (module docstring).

        Args:
            modulation: ``(n_envs, 4, 6)`` (rows :data:`MODULATION_NAMES`: ``gamma_scale >= 0``, ``leakage >= 0``,
                ``surface_scale > 0``, ``reaching_scale > 0``), or ``None`` to run the paper's law. ``n_envs`` must
                be the batch of the following calls.

        Raises:
            ValueError: naming the row, for a wrong shape, a non-finite value or one out of its range.
        """
        if modulation is None:
            self._modulation = None
            return
        m = validation.real_array(modulation, "modulation")
        if m.ndim != 3 or m.shape[1:] != (len(MODULATION_NAMES), N_DOF) or m.shape[0] == 0:
            raise ValueError(f"modulation must have shape (n_envs, {len(MODULATION_NAMES)}, {N_DOF}) (rows "
                             f"{MODULATION_NAMES}), got {m.shape}")
        for row, name in enumerate(MODULATION_NAMES):
            values = m[:, row]
            strict = name in ("surface_scale", "reaching_scale")
            ok = np.isfinite(values) & ((values > 0) if strict else (values >= 0))
            if not ok.all():
                raise ValueError(f"modulation {name} must be finite and {'>' if strict else '>='} 0, got "
                                 f"{values[~ok][:5].tolist()}")
        self._modulation = np.ascontiguousarray(m, dtype=float)

    @staticmethod
    def identity_modulation(n_envs: int) -> np.ndarray:
        """The multipliers that leave M4 unchanged, ``(n_envs, 4, 6)``."""
        return np.broadcast_to(np.asarray(MODULATION_IDENTITY, dtype=float)[None, :, None],
                               (int(n_envs), len(MODULATION_NAMES), N_DOF)).copy()

    def _modulation_rows(self, n_envs: int) -> np.ndarray | None:
        """The modulation for a batch of ``n_envs`` (``None`` if not set); refuses a batch it was not set for."""
        m = self._modulation
        if m is not None and m.shape[0] != n_envs:
            raise ValueError(f"M4's modulation was set for {m.shape[0]} environments, the batch has {n_envs}: call "
                             "set_modulation for this batch (or with None)")
        return m

    def _modulation_for_kernel(self) -> np.ndarray:
        m = self._modulation_rows(self._weights.shape[0])
        return super()._modulation_for_kernel() if m is None else m

    def _prepare_batch(self, n_envs: int) -> None:
        if self._weights is None or self._weights.shape[0] != n_envs:
            if self._weights is not None and np.any(self._weights):
                warn_reallocation(type(self).__name__, self._weights.shape[0], n_envs)
            self._weights = np.zeros((n_envs, self.n_rules, N_DOF))

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Zero the fuzzy weights of the environments where ``mask`` is true (all if ``None``)."""
        if self._weights is None:
            return
        if mask is None:
            self._weights[...] = 0.0
            return
        mask = np.asarray(mask, dtype=bool).reshape(-1)
        if mask.shape != (self._weights.shape[0],):
            raise ValueError(f"mask must have {self._weights.shape[0]} entries, got shape {mask.shape}")
        self._weights[mask] = 0.0

    # ------------------------------------------------------------------ control
    def control_terms(self, observation: np.ndarray, weights: np.ndarray | None = None,
                      modulation: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """All terms of eq. 27 for a batch, with ``weights`` (default: the current ``What``) and ``modulation``
        (default: the one set by :meth:`set_modulation`, if any); no state change."""
        t = self.tracking_errors(observation)
        n = t["e1"].shape[0]
        if weights is None:
            weights = self._weights if self._weights is not None and self._weights.shape[0] == n else \
                np.zeros((n, self.n_rules, N_DOF))
        if modulation is None:
            modulation = self._modulation_rows(n)
        gs = gr = None
        if modulation is not None:
            gs = self._surface_gain * modulation[:, MODULATION_NAMES.index("surface_scale")]
            gr = self._reaching_gain * modulation[:, MODULATION_NAMES.index("reaching_scale")]
        e1, e1_dot = t["e1"], t["e1_dot"]
        s = self.surface(e1, e1_dot, gs)
        psi = self.fuzzy_basis(e1, e1_dot)
        estimate = self.fuzzy_estimate(weights, psi)
        p_term = self.surface_rate_known_part(e1, e1_dot, gs)
        tau_r = self.reaching_control(s, gr)
        eta_ddot = t["eta_d_ddot"] - estimate - p_term - tau_r
        tau = self.nominal.wrench_for_pose_acceleration(t["eta"], t["nu"], eta_ddot, t["jdot_nu"])
        return {**t, "s": s, "psi": psi, "fuzzy_estimate": estimate, "P": p_term, "tau_r": tau_r,
                "eta_ddot_command": eta_ddot, "tau": tau}

    def compute_wrench(self, observation: np.ndarray) -> np.ndarray:
        """The wrench with the current ``What``; then ``What += dt gamma (s Psi - leakage What)`` (forward Euler).

        ``leakage = 0`` (default) is the paper's law; ``leakage > 0`` is sigma-modification (Ioannou &
        Kokotovic), an anti-windup variant **beyond the paper** that bounds the weights.
        """
        obs = self.as_batch(observation)
        self._prepare_batch(obs.shape[0])
        if self.backend == "numba":
            return self._compiled(obs)[0]
        terms = self.control_terms(obs, self._weights)
        update = terms["s"][:, None, :] * terms["psi"]
        modulation = self._modulation_rows(obs.shape[0])
        if modulation is not None:
            leakage = self.leakage + modulation[:, None, MODULATION_NAMES.index("leakage")]
            rate = (self.dt * self.gamma) * modulation[:, None, MODULATION_NAMES.index("gamma_scale")]
            self._weights += rate * (update - leakage * self._weights)
            return terms["tau"]
        if np.any(self.leakage):
            update = update - self.leakage * self._weights
        self._weights += (self.dt * self.gamma) * update
        return terms["tau"]
