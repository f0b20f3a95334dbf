"""The wheel is complete: built from a copy of the source tree, installed with ``--no-deps`` into a fresh virtual
environment outside the repository, it runs the documented commands there.

The fresh environment (``python -m venv --without-pip``) reaches the dependencies of the running interpreter
through one ``.pth`` line (its site-packages), after its own site-packages, so what is imported from
``rov_gym``, ``agents``, ``evaluate`` and ``train`` is the installed wheel and nothing else: the commands run
with the working directory in a temporary folder, ``PYTHONPATH`` unset, and the test checks where each package
was imported from. A data file missing from ``[tool.setuptools.package-data]`` fails here.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("rov_gym", "agents", "evaluate", "train")
#: Not part of the source a wheel is built from (build outputs, results, caches, virtual environments).
IGNORED = shutil.ignore_patterns(".git", ".venv", "venv", "build", "dist", "site", "results", "runs", "logs",
                                 "*.egg-info", "__pycache__", ".pytest_cache", ".ruff_cache", "*.pyc")


def _run(cmd: list[str], cwd: Path, env: dict[str, str], timeout: float = 300) -> str:
    proc = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, f"{cmd} failed ({proc.returncode}):\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    return proc.stdout


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, dict[str, str]]:
    """``(python of the fresh venv, a working directory outside the repository, the environment)``."""
    tmp = tmp_path_factory.mktemp("wheel")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    # Build from a copy: setuptools writes build/ and *.egg-info next to the sources it builds.
    src = tmp / "src"
    shutil.copytree(ROOT, src, ignore=IGNORED)
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--wheel-dir", str(tmp / "dist"),
          str(src)], tmp, env)
    (wheel,) = (tmp / "dist").glob("rovtrack-*.whl")

    venv = tmp / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], tmp, env)
    python = venv / "bin" / "python"
    purelib = "import sysconfig; print(sysconfig.get_paths()['purelib'])"
    site = Path(_run([str(python), "-c", purelib], tmp, env).strip())
    (site / "rovtrack_test_dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    _run([sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps", "--no-compile", str(wheel)],
         tmp, env)
    work = tmp / "work"
    work.mkdir()
    return python, work, env


def test_the_packages_come_from_the_wheel(installed: tuple[Path, Path, dict[str, str]]) -> None:
    python, work, env = installed
    code = f"import json, importlib; print(json.dumps({{p: importlib.import_module(p).__file__ for p in {PACKAGES}}}))"
    out = _run([str(python), "-c", code], work, env)
    venv = python.parent.parent
    for package, path in json.loads(out).items():
        assert Path(path).is_relative_to(venv), f"{package} imported from {path}, not from the installed wheel"
        assert not Path(path).is_relative_to(ROOT), f"{package} imported from the repository"
    # every data file of the source packages is in the installed ones
    installed_root = Path(json.loads(out)["rov_gym"]).parents[1]
    for data in ("rov_gym/vehicles", "agents/pretrained", "agents/pretrained/seeds", "train/zoo"):
        shipped = sorted(p.name for p in (ROOT / data).iterdir() if p.is_file() and p.suffix != ".py")
        got = sorted(p.name for p in (installed_root / data).iterdir() if p.is_file() and p.suffix != ".py")
        assert shipped and got == shipped, f"{data}: the wheel has {got}, the source {shipped}"


def test_list_and_a_short_run(installed: tuple[Path, Path, dict[str, str]]) -> None:
    python, work, env = installed
    listing = _run([str(python), "-m", "evaluate", "list"], work, env)
    for name in ("paper-example-2", "field", "M4", "M4+residual", "PPO", "SAC", "bluerov2_heavy"):
        assert name in listing, f"{name} missing from `python -m evaluate list`:\n{listing}"
    out = work / "run"
    _run([str(python), "-m", "evaluate", "run", "--scenario", "field", "--set", "duration=0.5", "--policies", "M4",
          "M4+residual", "PPO", "--seeds", "300000", "--out", str(out), "--no-figures", "--workers", "1",
          "--no-progress"], work, env)
    results = json.loads((out / "results.json").read_text())
    assert (out / "report.md").is_file() and len(results["runs"]) == 3
    # the console script installed with the wheel runs the same command line
    assert "paper-example-2" in _run([str(python.parent / "rovtrack-evaluate"), "list"], work, env)


def test_the_learned_table_from_the_shipped_seeds(installed: tuple[Path, Path, dict[str, str]]) -> None:
    python, work, env = installed
    out = work / "learned"
    _run([str(python), "-m", "evaluate", "learned", "--out", str(out), "--episodes", "2", "--scenarios", "suite-helix",
          "--policies", "M4", "M4+residual", "--workers", "1", "--no-progress"], work, env)
    table = (out / "learned.md").read_text()
    assert "M4+residual" in table and "training seeds" in table, table


def test_the_zoo_files_through_importlib_resources(installed: tuple[Path, Path, dict[str, str]]) -> None:
    python, work, env = installed
    path = Path(_run([str(python), "-m", "train.zoo", "ppo"], work, env).strip())
    assert path.is_relative_to(python.parent.parent) and path.name == "ppo.yml"
    text = _run([str(python), "-c", "from train.zoo import ALGOS, config_text; "
                 "print('\\n'.join(config_text(a) for a in ALGOS))"], work, env)
    assert text.count("ROVTrack-v0:") == 2 and "SurvivalBonus" in text
    assert path.read_text() == (ROOT / "train" / "zoo" / "ppo.yml").read_text()
