"""Serial or threaded: run a batched compiled kernel the way that has been faster lately.

Every batched kernel of the package (the simulator's step, the controllers' laws) exists as a serial
and a threaded (``numba.prange``) version that give bit-identical results: each row is computed on its
own, in the same order. Threads pay off on an idle machine above :data:`PARALLEL_THRESHOLD` rows, but
on a shared one a threaded call waits at its barrier for a thread the OS has not scheduled: measured
10-20x slower than the serial call with other jobs on both cores. :class:`SerialOrThreaded` therefore
times its calls and uses the faster version, probing the other one now and then (less often while it
keeps losing). The choice changes the speed only, never a result.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from functools import partial
from typing import Any

import numba

#: Below this many rows the serial kernel is used (a thread wake-up costs more than the rows).
PARALLEL_THRESHOLD = 64


class SerialOrThreaded:
    """Call ``serial(*args)`` or ``threaded(*args)``, whichever has the lower recent cost per call.

    Args:
        serial, threaded: The two versions of one kernel (same arguments, same results).
        probe_every: Calls between two probes of the version not in use (doubles, up to
            ``max_probe_every``, each time the probe loses; back to ``probe_every`` when it wins).

    Attributes:
        force: ``None`` (default: choose by speed), ``"serial"`` or ``"threaded"`` (tests, benchmarks).
    """

    force: str | None = None

    def __init__(self, serial: Callable[..., Any], threaded: Callable[..., Any], *, probe_every: int = 32,
                 max_probe_every: int = 1024) -> None:
        self.serial, self.threaded = serial, threaded
        self.probe_every, self.max_probe_every = probe_every, max_probe_every
        self._cost: list[float | None] = [None, None]  # seconds per call (moving average): serial, threaded
        self._calls = [0, 0]
        self._use = 1
        self._interval = probe_every
        self._countdown = 0

    def _fixed(self, n_rows: int) -> Callable[..., Any] | None:
        """The version every call with ``n_rows`` rows uses now (forced, or serial below the threshold); ``None``
        while the choice is made by speed."""
        if self.force is not None:
            return self.threaded if self.force == "threaded" else self.serial
        if n_rows < PARALLEL_THRESHOLD or numba.get_num_threads() == 1:
            return self.serial
        return None

    def kernel_for(self, n_rows: int) -> Callable[..., Any]:
        """A callable of the kernel's arguments for a call with ``n_rows`` rows: the fixed version itself where
        there is one (one Python call less per step, which a single environment feels), else this dispatcher."""
        fixed = self._fixed(n_rows)
        return fixed if fixed is not None else partial(self, n_rows)

    def __call__(self, n_rows: int, *args: Any) -> Any:
        fixed = self._fixed(n_rows)
        if fixed is not None:
            return fixed(*args)
        mode = self._use
        probing = self._cost[1 - mode] is None or self._countdown <= 0
        if probing:
            mode = 1 - mode
        t0 = time.perf_counter()
        out = (self.threaded if mode else self.serial)(*args)
        cost = time.perf_counter() - t0
        self._calls[mode] += 1
        if self._calls[mode] == 1:  # the first call loads (or compiles) the kernel: not a cost sample
            return out
        # a probe is a fresh sample of a version not used for a while; the version in use is averaged
        old = self._cost[mode]
        self._cost[mode] = cost if probing or old is None else 0.7 * old + 0.3 * cost
        self._countdown -= 1
        if probing:
            other = self._cost[1 - mode]
            if other is None or self._cost[mode] < other:
                self._use, self._interval = mode, self.probe_every
            else:
                self._interval = min(2 * self._interval, self.max_probe_every)
            self._countdown = self._interval
        return out

    @property
    def using_threads(self) -> bool:
        """Whether the threaded version is the one in use (for large batches)."""
        return self._use == 1
