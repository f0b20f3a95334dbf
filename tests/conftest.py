"""Shared test fixtures."""

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pytest


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture
def cli_error(capsys: pytest.CaptureFixture) -> Callable[[Callable[..., Any], Sequence[str]], tuple[int, str]]:
    """``cli_error(main, argv) -> (exit status, error line)`` of a command line's ``main`` (argparse's
    ``SystemExit`` included); fails on a traceback or on anything but exactly one error line."""

    def run(main: Callable[..., Any], argv: Sequence[str]) -> tuple[int, str]:
        try:
            status = main(list(argv))
        except SystemExit as exc:
            status = exc.code
        err = capsys.readouterr().err
        assert "Traceback" not in err, err
        lines = [line for line in err.strip().splitlines() if "error:" in line]
        assert len(lines) == 1, err
        return status, lines[0]

    return run
