"""Shared test fixtures."""

from collections.abc import Callable, Iterator, Sequence
from typing import Any

import numpy as np
import pytest


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture(autouse=True, scope="session")
def sb3_log_dir(tmp_path_factory: pytest.TempPathFactory) -> Iterator[None]:
    """SB3's ``learn`` without a custom logger makes an empty ``SB3-<time>`` folder per call in the system temp
    directory (or ``$SB3_LOGDIR``): keep those inside pytest's own temp tree."""
    mp = pytest.MonkeyPatch()
    mp.setenv("SB3_LOGDIR", str(tmp_path_factory.mktemp("sb3-logs")))
    yield
    mp.undo()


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
