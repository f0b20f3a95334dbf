"""``python -m train.diagnose``: the statistics it prints, and a run on a saved checkpoint."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from train.cli import build_parser, run  # noqa: E402
from train.diagnose import action_statistics, main, spectrum_statistics  # noqa: E402


def test_action_statistics_of_an_action_that_flips_every_step():
    a = np.empty((20, 2, 2))
    a[:, :, 0] = 0.3 * (-1.0) ** np.arange(20)[:, None]  # flips every step
    a[:, :, 1] = 0.2  # holds
    s = action_statistics(a)
    np.testing.assert_allclose(s["mean_abs"], [0.3, 0.2])
    np.testing.assert_allclose(s["mean_abs_change"], [0.6, 0.0])
    np.testing.assert_allclose(s["sign_changes"], [1.0, 0.0])


def test_spectrum_statistics_find_a_limit_cycle_and_an_offset():
    """A 3 Hz roll cycle, a 0.05 Hz pitch wander and a constant yaw offset, sampled at 20 Hz for 40 s."""
    dt = 0.05
    t = np.arange(0, 40, dt)[:, None]
    ones = np.ones((1, 3))  # 3 episodes
    e = np.stack([0.1 * np.sin(2 * np.pi * 3.0 * t + np.arange(3)), 0.05 * np.sin(2 * np.pi * 0.05 * t) * ones,
                  0.02 + 0 * t * ones], axis=-1)  # (T, episodes, axes)
    s = spectrum_statistics(e, dt)
    assert s["dominant_hz"][0] == pytest.approx(3.0, abs=0.03) and s["dominant_hz"][1] == pytest.approx(0.05, abs=0.03)
    assert s["share_above"][0] > 0.99 and s["share_above"][1] < 0.01 and s["share_above"][2] == 0.0
    np.testing.assert_allclose(s["rms"][:2], [0.1 / np.sqrt(2), 0.05 / np.sqrt(2)], rtol=0.02)
    assert s["mean"][2] == pytest.approx(0.02)


def test_diagnose_runs_on_a_saved_checkpoint(tmp_path, capsys, cli_error):
    out = tmp_path / "run"
    argv = ["--base", "none", "--steps", "200", "--out", str(out), "--n-envs", "4", "--train-duration", "0.5",
            "--eval-freq", "0", "--checkpoint-freq", "0", "--no-progress", "--verbose", "0"]
    run(build_parser().parse_args(argv), argv)
    assert main([str(out / "model.zip"), "--episodes", "2", "--duration", "1", "--after", "0", "--noise-off"]) == 0
    text = capsys.readouterr().out
    assert "2 validation episodes" in text and "power share above 1 Hz" in text and "residual_flip_rate" in text
    status, line = cli_error(main, [str(out / "missing.zip")])
    assert status != 0 and "not found" in line
