"""What every command line of the project shares: checked argument types and the atomic results directory.

Used by ``python -m evaluate``, ``python -m evaluate robustness``, ``python -m train`` and ``python -m
train.sweep``:

* **Argument types** (:func:`seed_list`, :func:`integer_type`, :func:`real_type`, :func:`scenario_type`) for
  ``argparse``: a bad value ends the command with argparse's usage line, a one-line
  ``prog: error: argument --decimate: must be an integer >= 1, got '0'`` and exit status 2, before anything
  runs. A bad value that can only be found after parsing (an unknown policy or scenario field) goes through
  :func:`run_checked` to the same one-line ``prog: error: ...`` and status 2 (no traceback).
* **The results directory** (:func:`results_directory`): everything is written into a hidden sibling
  ``.<name>.partial-<pid>-<hex>`` and moved into place only when the block completes, so a failed or
  interrupted run leaves nothing behind; an existing directory is replaced (with ``--overwrite``) only
  when the new one is complete, and only if this tool wrote it (it holds ``config.json``).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import secrets
import shutil
import sys
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from evaluate.engine.policies import parse_value, resolve_policy
from rov_gym import validation

#: Exceptions that mean "bad input" (named by the project's checks): one line, exit status 2.
BAD_INPUT = (ValueError, TypeError, FileExistsError)


class OutputExistsError(FileExistsError):
    """The results directory exists and ``--overwrite`` was not given (or it is not a results directory)."""


def prepare_out_dir(out: Path, overwrite: bool, marker: str = "config.json") -> None:
    """Refuse an existing ``out`` unless ``overwrite``; with it, only a directory this tool wrote (it holds
    ``marker``) may be replaced, never another one. An empty directory holds nothing to lose: always
    accepted. Call it before any work, to fail fast."""
    out = Path(out)
    if not out.exists() or (out.is_dir() and not any(out.iterdir())):
        return
    if not overwrite:
        raise OutputExistsError(f"results directory {str(out)!r} exists; pass --overwrite to replace it")
    if not out.is_dir():
        raise OutputExistsError(f"{str(out)!r} exists and is not a directory")
    if not (out / marker).is_file():
        raise OutputExistsError(f"{str(out)!r} is not empty and holds no {marker} (not a results directory "
                                "written by this tool); refusing to replace it even with --overwrite")


@contextlib.contextmanager
def results_directory(out: Path | str, overwrite: bool = False) -> Iterator[Path]:
    """Write a results directory atomically: yields an empty temporary directory beside ``out``.

    When the block completes, the temporary directory becomes ``out`` (an existing ``out`` that
    :func:`prepare_out_dir` allows to replace is removed only then); when it raises (or is interrupted),
    the temporary directory is deleted and ``out`` is left as it was.
    """
    out = Path(out)
    prepare_out_dir(out, overwrite)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.parent / f".{out.name}.partial-{os.getpid()}-{secrets.token_hex(3)}"
    tmp.mkdir()
    try:
        yield tmp
        prepare_out_dir(out, overwrite)  # still replaceable after the work (another process may have written it)
        if out.exists():
            old = out.parent / f".{out.name}.replaced-{os.getpid()}-{secrets.token_hex(3)}"
            out.rename(old)
            tmp.rename(out)
            shutil.rmtree(old)
        else:
            tmp.rename(out)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


# ------------------------------------------------------------------ argument types
def _argument_type(check: Callable[[str], Any], label: str) -> Callable[[str], Any]:
    """An argparse ``type=``: ``check(text)``, with the project's ``ValueError``/``TypeError`` message as argparse's."""

    def parse(text: str) -> Any:
        try:
            return check(text)
        except (ValueError, TypeError) as exc:
            raise argparse.ArgumentTypeError(str(exc).strip()) from None

    parse.__name__ = label
    return parse


def _number(text: str, convert: Callable[[str], Any], what: str) -> Any:
    try:
        return convert(text.strip())
    except ValueError:
        raise ValueError(f"expected {what}, got {text!r}") from None


def integer_type(minimum: int | None = None, maximum: int | None = None) -> Callable[[str], int]:
    """``type=`` for an integer in ``[minimum, maximum]``: ``argument --decimate: must be an integer >= 1, got 0``."""
    return _argument_type(lambda t: validation.integer(_number(t, int, "an integer"), "", minimum=minimum,
                                                       maximum=maximum), "integer")


def real_type(minimum: float | None = None, maximum: float | None = None, *, strict_minimum: bool = False
              ) -> Callable[[str], float]:
    """``type=`` for a finite real number in the range (``nan`` and ``inf`` refused)."""
    return _argument_type(lambda t: validation.real_number(_number(t, float, "a number"), "", minimum=minimum,
                                                           maximum=maximum, strict_minimum=strict_minimum), "real")


def parse_seed_item(text: str) -> list[int]:
    """One ``--seeds`` item: ``"7"``, a range ``"3-5"`` (inclusive) or a list ``"7,9,11-12"``; seeds are >= 0."""
    seeds: list[int] = []
    for part in str(text).split(","):
        part = part.strip()
        if not part:
            continue
        start, sep, stop = part.partition("-") if not part.startswith("-") else (part, "", "")
        try:
            first, last = int(start), int(stop) if sep else int(start)
        except ValueError:
            raise ValueError(f"bad seed {part!r}: expected an integer >= 0 or a range like 0-9") from None
        if first < 0:
            raise ValueError(f"bad seed {part!r}: seeds must be integers >= 0")
        if last < first:
            raise ValueError(f"bad seed range {part!r}: the end ({last}) is below the start ({first}); "
                             f"write {last}-{first}")
        seeds.extend(range(first, last + 1))
    if not seeds:
        raise ValueError(f"no seed in {text!r}")
    return seeds


#: ``type=`` of a ``--seeds`` item (see :func:`parse_seed_item`); flatten the list of lists with :func:`seed_list`.
seed_item = _argument_type(parse_seed_item, "seeds")


def seed_list(items: Sequence[list[int]] | None) -> list[int] | None:
    """The seeds of ``--seeds`` items parsed by :data:`seed_item` (``None`` when none were given)."""
    return [s for item in items for s in item] if items else None


def scenario_type(text: str) -> str:
    """``type=`` for a bundled scenario name (the error lists the valid names)."""
    from rov_gym import get_scenario

    return _argument_type(lambda t: get_scenario(t).name, "scenario")(text)


def parse_seeds(items: Sequence[str] | None) -> list[int] | None:
    """``["0", "3-5", "7,9"] -> [0, 3, 4, 5, 7, 9]`` (see :func:`parse_seed_item`; ``None`` when no items)."""
    return seed_list([parse_seed_item(item) for item in items]) if items else None


def error_status(parser: argparse.ArgumentParser, exc: BaseException) -> int:
    """``prog: error: <message>`` (one line) on stderr; returns the exit status 2, as argparse uses."""
    message = " ".join(str(exc).split()) or type(exc).__name__
    print(f"{parser.prog}: error: {message}", file=sys.stderr)
    return 2


def run_checked(parser: argparse.ArgumentParser, call: Callable[[], int | None],
                errors: tuple[type[BaseException], ...] = BAD_INPUT) -> int:
    """``call()``'s exit status (``None`` is 0); one of ``errors`` ends in :func:`error_status` (no traceback)."""
    try:
        return call() or 0
    except errors as exc:
        return error_status(parser, exc)


# ------------------------------------------------------------------ execution backend
def add_backend_arguments(p: argparse.ArgumentParser) -> None:
    """``--backend``, ``--ray-address``, ``--batch-size``, ``--max-retries`` (read by :func:`backend_kwargs`)."""
    from evaluate.engine.ray_backend import BACKENDS, DEFAULT_MAX_RETRIES

    p.add_argument("--backend", choices=BACKENDS, default="local",
                   help="local: worker processes on this machine; ray: Ray tasks on the cluster ray.init reaches")
    p.add_argument("--ray-address", default=None,
                   help="Ray cluster address (default: $RAY_ADDRESS, else a local cluster started for the run)")
    p.add_argument("--batch-size", type=integer_type(1), default=None,
                   help="episodes per batch/task (default: about 4 batches per CPU per group, within memory)")
    p.add_argument("--max-retries", type=integer_type(0), default=DEFAULT_MAX_RETRIES,
                   help=f"retries of a failed Ray task (default {DEFAULT_MAX_RETRIES})")


def backend_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    """The :func:`evaluate.engine.ray_backend.run_specs` keyword arguments of :func:`add_backend_arguments`' options."""
    return {"backend": args.backend, "address": args.ray_address, "batch_size": args.batch_size,
            "max_retries": args.max_retries}


# ------------------------------------------------------------------ what the run commands share
def parse_sets(items: Sequence[str] | None) -> dict[str, Any]:
    """``["tc=7", "current_ned=(0.1,0.05,0)"] -> {"tc": 7, "current_ned": (0.1, 0.05, 0)}``."""
    out: dict[str, Any] = {}
    for item in items or ():
        key, eq, value = item.partition("=")
        if not eq or not key.strip():
            raise ValueError(f"bad --set {item!r}: expected field=value (a Scenario field)")
        out[key.strip()] = parse_value(value)
    return out


def validate_runs(scenarios: Sequence[str], policies: Sequence[str], sets: dict[str, Any]) -> None:
    """Fail before any simulation: unknown scenario or field, unknown policy (messages list the valid ones)."""
    from rov_gym import ROVTrackEnv, get_scenario

    for sc in scenarios:
        get_scenario(sc, **sets)
    env = ROVTrackEnv(scenarios[0], **sets)
    labels: dict[str, str] = {}
    for p in policies:
        rp = resolve_policy(p, env)
        for w in rp.params.get("warnings", []) if rp.kind == "sb3" else ():  # also in report.md
            print(f"warning: {rp.label}: {w}", file=sys.stderr)
        if rp.label in labels:
            raise ValueError(f"--policies {labels[rp.label]!r} and {p!r} both run as {rp.label!r}: give each "
                             "policy once (a run's label names what ran)")
        labels[rp.label] = p
    env.close()
