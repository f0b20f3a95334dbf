"""Hugging Face's distribution ``evaluate`` beside ROVTrack's package ``evaluate``: simulated with a fake
``evaluate-0.4.3.dist-info`` in a temporary site directory, the clash is refused with an error naming both
distributions and the fix, at ``import evaluate`` and at ``python -m evaluate`` (also when the other
distribution's ``__init__.py`` has replaced ours); without it, or with the documented override, it runs."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _fake_huggingface_evaluate(site: Path) -> None:
    info = site / "evaluate-0.4.3.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: evaluate\nVersion: 0.4.3\n"
                                   "Summary: HuggingFace community-driven open-source library of evaluation\n")
    (info / "top_level.txt").write_text("evaluate\n")


def _python(args: list[str], path: list[Path], cwd: Path, **extra: str) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "ROVTRACK_IGNORE_EVALUATE_CLASH"}
    env.update(PYTHONPATH=os.pathsep.join(str(p) for p in path), **extra)
    return subprocess.run([sys.executable, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=120)


def _assert_refused(proc: subprocess.CompletedProcess) -> None:
    assert proc.returncode != 0
    err = proc.stderr
    assert "EvaluateNameClashError" in err, err[-2000:]
    for words in ("'rovtrack'", "'evaluate' 0.4.3", "HuggingFace community-driven", "virtual environment of its own",
                  "ROVTRACK_IGNORE_EVALUATE_CLASH=1"):
        assert words in err, f"{words!r} missing from:\n{err[-2000:]}"


@pytest.fixture()
def fake_site(tmp_path: Path) -> Path:
    site = tmp_path / "site-packages"
    _fake_huggingface_evaluate(site)
    return site


def test_import_and_the_command_refuse_the_clash(fake_site: Path, tmp_path: Path) -> None:
    _assert_refused(_python(["-c", "import evaluate"], [ROOT, fake_site], tmp_path))
    _assert_refused(_python(["-m", "evaluate", "list"], [ROOT, fake_site], tmp_path))


def test_the_command_refuses_when_the_other_init_replaced_ours(fake_site: Path, tmp_path: Path) -> None:
    """Hugging Face's ``evaluate`` installed over ours: its ``__init__.py`` (here a stub) runs, ours does not."""
    shutil.copytree(ROOT / "evaluate", fake_site / "evaluate", ignore=shutil.ignore_patterns("__pycache__"))
    (fake_site / "evaluate" / "__init__.py").write_text('"""Stand-in for Hugging Face\'s evaluate/__init__.py."""\n')
    assert _python(["-c", "import evaluate"], [fake_site, ROOT], tmp_path).returncode == 0  # nothing of ours ran
    _assert_refused(_python(["-m", "evaluate", "list"], [fake_site, ROOT], tmp_path))


def test_without_the_other_distribution_or_with_the_override_it_runs(fake_site: Path, tmp_path: Path) -> None:
    assert "M4" in _python(["-m", "evaluate", "list"], [ROOT], tmp_path).stdout
    proc = _python(["-m", "evaluate", "list"], [ROOT, fake_site], tmp_path, ROVTRACK_IGNORE_EVALUATE_CLASH="1")
    assert proc.returncode == 0 and "M4" in proc.stdout, proc.stderr[-2000:]
