"""The reference rows the simulator hands to its compiled step: ``[eta_d, eta_d_dot, eta_d_ddot]`` ``(N, 18)``.

Before each control step the simulator asks for every environment's reference at its time after the step
(:meth:`ReferenceRows.next_rows`), passes the ``(N, 18)`` block to the kernel, and commits it
(:meth:`ReferenceRows.commit`) for the environments that stepped. Three sources:

* :class:`TableRows`: a reference of time alone (the paper's helix and setpoint, a user's trajectory),
  tabulated once per episode grid (``n_steps + 1`` rows shared by all environments) and gathered per step;
* :class:`FamilyRows`: a :class:`~rov_gym.references.base.ReferenceFamily` with one parameter row per
  environment, evaluated in batched NumPy at each environment's time;
* :class:`ModelRows`: a stateful family (the reference model), integrated one step per control period;
* :class:`MixtureRows`: a family drawn per episode among several, each environment delegated to its family's rows.

Memory: the table is one episode for all environments, the others ``O(N)``: no per-environment episode table.
"""

from __future__ import annotations

from collections.abc import Sequence

import numba as nb
import numpy as np

from rov_gym.references.base import ReferenceFamily

Index = np.ndarray


class ReferenceRows:
    """Interface of a reference source for ``n`` environments on the grid ``k dt``, ``k <= n_steps``."""

    def __init__(self, n: int, n_steps: int, dt: float) -> None:
        self.n, self.n_steps, self.dt = n, n_steps, dt

    def reset(self, idx: Index, rngs: Sequence[np.random.Generator]) -> None:
        """Draw the reference of each environment in ``idx`` from ``rngs[i]`` (after the simulator's draws)."""

    def rows(self, idx: Index, steps: np.ndarray) -> np.ndarray:
        """The reference ``(len(idx), 18)`` of environments ``idx`` at steps ``steps`` (clamped)."""
        raise NotImplementedError

    def next_rows(self, steps: np.ndarray, idx: Index | None = None) -> np.ndarray:
        """The reference ``(n, 18)`` (C-contiguous) of every environment (or ``(len(idx), 18)`` of those in
        ``idx``) one step after ``steps`` (``(n,)``, every environment's step); valid until the next call."""
        raise NotImplementedError

    def commit(self, active: np.ndarray) -> None:
        """The environments ``active`` (bool ``(n,)``) took the step :meth:`next_rows` prepared."""

    def _times(self, steps: np.ndarray) -> np.ndarray:
        return np.minimum(steps, self.n_steps) * self.dt


@nb.njit(cache=True)
def _gather_next(table, steps, last, out):
    """``out[r] = table[min(steps[r] + 1, last)]`` (compiled: at one environment NumPy's gather costs more than
    the control step's physics; element by element: a row view per environment costs two atomic
    reference-count updates, more than the row's copy)."""
    for r in range(steps.shape[0]):
        k = min(steps[r] + 1, last)
        for c in range(table.shape[1]):
            out[r, c] = table[k, c]
    return out


class TableRows(ReferenceRows):
    """A time-only reference tabulated on the episode grid: ``table (n_steps + 1, 18)``."""

    def __init__(self, table: np.ndarray, n: int, n_steps: int, dt: float) -> None:
        super().__init__(n, n_steps, dt)
        self.table = table
        self._buffer = np.empty((n, table.shape[1]))

    def rows(self, idx: Index, steps: np.ndarray) -> np.ndarray:
        return self.table[np.minimum(steps, self.n_steps)]

    def next_rows(self, steps: np.ndarray, idx: Index | None = None) -> np.ndarray:
        if idx is None:  # the simulator's call, every step: into one buffer (valid until the next call)
            if self.n == 1:  # the table's own row, a (1, 18) view: no gather
                k = min(int(steps[0]) + 1, self.n_steps)
                return self.table[k:k + 1]
            return _gather_next(self.table, steps, self.n_steps, self._buffer)
        return _gather_next(self.table, steps[idx], self.n_steps, np.empty((len(idx), self.table.shape[1])))


class FamilyRows(ReferenceRows):
    """A closed-form family, one parameter row per environment (``params (n, k)``, drawn at reset)."""

    def __init__(self, family: ReferenceFamily, n: int, n_steps: int, dt: float) -> None:
        super().__init__(n, n_steps, dt)
        self.family = family
        self.params = np.zeros((n, family.n_params))
        self._gathered: tuple[Index | None, np.ndarray] = (None, self.params)

    def reset(self, idx: Index, rngs: Sequence[np.random.Generator]) -> None:
        for i in idx:
            self.params[i] = self.family.draw(rngs[i])
        if not np.isfinite(self.params[idx]).all():
            raise ValueError(f"the {self.family.name!r} family drew non-finite parameters")
        self._gathered = (None, self.params)

    def params_of(self, idx: Index | None) -> np.ndarray:
        """``params[idx]``, gathered once per index array (the parameters change only at reset)."""
        if idx is None:
            return self.params
        if self._gathered[0] is not idx:
            self._gathered = (idx, self.params[idx])
        return self._gathered[1]

    def rows(self, idx: Index, steps: np.ndarray) -> np.ndarray:
        return np.concatenate(self.family.evaluate(self.params[idx], self._times(steps)), axis=1)

    def next_rows(self, steps: np.ndarray, idx: Index | None = None) -> np.ndarray:
        times = self._times((steps if idx is None else steps[idx]) + 1)
        return np.concatenate(self.family.evaluate(self.params_of(idx), times), axis=1)


class ModelRows(FamilyRows):
    """A stateful family: its state ``(n, ...)`` advances with the plant (held once the episode's end is reached)."""

    def __init__(self, family: ReferenceFamily, n: int, n_steps: int, dt: float) -> None:
        super().__init__(family, n, n_steps, dt)
        self.state = family.initial_state(n)
        self._staged: tuple[Index | None, np.ndarray] = (None, self.state.copy())

    def reset(self, idx: Index, rngs: Sequence[np.random.Generator]) -> None:
        super().reset(idx, rngs)
        self.state[idx] = self.family.initial_state(len(idx))

    def rows(self, idx: Index, steps: np.ndarray) -> np.ndarray:
        return np.concatenate(self.family.output(self.state[idx]), axis=1)

    def next_rows(self, steps: np.ndarray, idx: Index | None = None) -> np.ndarray:
        sel = slice(None) if idx is None else idx
        state, steps = self.state[sel], steps[sel]
        advanced = self.family.advance(self.params_of(idx), state, self._times(steps), self.dt)
        ended = (steps >= self.n_steps).reshape((-1,) + (1,) * (state.ndim - 1))
        staged = np.where(ended, state, advanced)
        self._staged = (idx, staged)
        return np.concatenate(self.family.output(staged), axis=1)

    def commit(self, active: np.ndarray) -> None:
        idx, staged = self._staged
        if idx is None:
            self.state[active] = staged[active]
        else:
            mine = active[idx]
            self.state[idx[mine]] = staged[mine]


def rows_for(family: ReferenceFamily, n: int, n_steps: int, dt: float) -> FamilyRows:
    """The rows of a family: :class:`ModelRows` for a stateful one, else :class:`FamilyRows`."""
    return (ModelRows if family.stateful else FamilyRows)(family, n, n_steps, dt)


class MixtureRows(ReferenceRows):
    """One family per episode, drawn uniformly from ``families`` (first draw of the reference at reset)."""

    def __init__(self, families: Sequence[ReferenceFamily], n: int, n_steps: int, dt: float) -> None:
        super().__init__(n, n_steps, dt)
        self.families = tuple(families)
        self.parts = [rows_for(f, n, n_steps, dt) for f in self.families]
        self.choice = np.zeros(n, dtype=np.int64)
        self._members = self._group(self.choice)
        self._parts_stepped: list[FamilyRows] = []

    def _group(self, choice: np.ndarray) -> list[Index]:
        """The environments of each family, in order (recomputed at reset only)."""
        return [np.flatnonzero(choice == f) for f in range(len(self.families))]

    def reset(self, idx: Index, rngs: Sequence[np.random.Generator]) -> None:
        for i in idx:
            self.choice[i] = rngs[i].integers(len(self.families))
        for f, part in enumerate(self.parts):
            part.reset(idx[self.choice[idx] == f], rngs)
        self._members = self._group(self.choice)

    def rows(self, idx: Index, steps: np.ndarray) -> np.ndarray:
        out = np.empty((len(idx), 18))
        picks = self.choice[idx]
        for f, part in enumerate(self.parts):
            mine = picks == f
            if mine.any():
                out[mine] = part.rows(idx[mine], steps[mine])
        return out

    def next_rows(self, steps: np.ndarray, idx: Index | None = None) -> np.ndarray:
        if idx is not None:  # a subset: group it on the fly
            out = np.empty((len(idx), 18))
            picks = self.choice[idx]
            rows_of = [np.flatnonzero(picks == f) for f in range(len(self.parts))]
            groups = [(rows, idx[rows]) for rows in rows_of]
        else:
            out = np.empty((self.n, 18))
            groups = [(m, m) for m in self._members]
        self._parts_stepped = []
        for part, (rows, members) in zip(self.parts, groups, strict=True):
            if len(members):
                out[rows] = part.next_rows(steps, members)
                self._parts_stepped.append(part)
        return out

    def commit(self, active: np.ndarray) -> None:
        for part in self._parts_stepped:
            part.commit(active)
