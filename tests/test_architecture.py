"""The layers point one way (README, docs/architecture.md), read from the source with ``ast``.

Every ``import`` counts, at module level or inside a function: a function-local import is still an
arrow at run time. The rules:

* ``rov_gym`` imports nothing of ``agents``, ``train``, ``evaluate``, and no Stable-Baselines3 or torch
  outside its SB3 adapter (``rov_gym/sb3.py``);
* ``agents`` imports neither ``train`` nor ``evaluate``; ``evaluate`` does not import ``train``;
* inside ``evaluate`` the job layers point one way (:data:`EVALUATE_LAYERS`): ``metrics`` <- ``engine`` <-
  ``cli_common`` <- ``output`` <- ``studies`` <- the command line (``evaluate``, ``evaluate.cli``); a module
  imports its own layer or lower ones only, and only ``train`` imports the aliases :data:`TRAIN_ALIASES`;
* no module imports a private (``_``-prefixed) name of another package;
* no import cycle between files.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("rov_gym", "agents", "train", "evaluate")
#: package -> the project packages it must never import
FORBIDDEN = {"rov_gym": {"agents", "train", "evaluate"}, "agents": {"train", "evaluate"}, "evaluate": {"train"}}
LEARNING_LIBS = ("stable_baselines3", "torch")
SB3_ADAPTERS = {"rov_gym.sb3"}
#: The layers inside ``evaluate``, lowest first (a module prefix each); every other module of ``evaluate`` (the
#: package, its command line) is above them all. The engine parses no command line: ``cli_common`` is above it.
EVALUATE_LAYERS = ("evaluate.metrics", "evaluate.engine", "evaluate.cli_common", "evaluate.output", "evaluate.studies")
#: Old paths of engine modules that ``train/cli.py`` and ``train/sweep.py`` still import; nothing else may.
TRAIN_ALIASES = {"evaluate.provenance", "evaluate.policies", "evaluate.runner", "evaluate.ray_backend"}


def module_name(path: Path, root: Path = ROOT) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def project_modules(root: Path = ROOT) -> dict[str, Path]:
    return {module_name(p, root): p for pkg in PACKAGES for p in sorted((root / pkg).rglob("*.py"))}


def imports_of(path: Path, module: str) -> list[tuple[str, tuple[str, ...], int]]:
    """``(imported module, imported names, line)`` for every import statement in the file."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.extend((a.name, (), node.lineno) for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative import
                anchor = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                base = ".".join([*anchor, base] if base else anchor)
            out.append((base, tuple(a.name for a in node.names), node.lineno))
    return out


def import_graph(root: Path = ROOT) -> dict[str, set[str]]:
    """File-level graph: module -> project modules it imports (``from pkg import mod`` resolves to ``pkg.mod``)."""
    mods = project_modules(root)
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for mod, path in mods.items():
        for target, names, _ in imports_of(path, mod):
            if target.split(".")[0] not in PACKAGES:
                continue
            hits = [f"{target}.{n}" for n in names if f"{target}.{n}" in mods]
            if not hits:
                hits = [target] if target in mods else []
            graph[mod].update(h for h in hits if h != mod)
    return graph


def evaluate_layer(mod: str) -> int:
    """The index of ``mod``'s layer in :data:`EVALUATE_LAYERS` (``len(EVALUATE_LAYERS)`` above them all)."""
    for i, prefix in enumerate(EVALUATE_LAYERS):
        if mod == prefix or mod.startswith(prefix + "."):
            return i
    return len(EVALUATE_LAYERS)


def _layer_name(i: int) -> str:
    return EVALUATE_LAYERS[i].rpartition(".")[2] if i < len(EVALUATE_LAYERS) else "command line"


def evaluate_violations(mod: str, targets: list[str], where: str) -> list[str]:
    """An arrow up the layers inside ``evaluate``, or to an alias from outside ``train``."""
    bad = []
    for target in targets:
        if target in TRAIN_ALIASES and mod.split(".")[0] != "train":
            bad.append(f"{where}: the alias {target} is for train only; import the engine's module")
        if mod.split(".")[0] == "evaluate" and target.split(".")[0] == "evaluate" \
                and evaluate_layer(target) > evaluate_layer(mod):
            bad.append(f"{where}: inside evaluate, {_layer_name(evaluate_layer(mod))} must not import "
                       f"{_layer_name(evaluate_layer(target))} (layers {' <- '.join(map(_layer_name, range(6)))})")
    return bad


def layer_violations(root: Path = ROOT) -> list[str]:
    bad = []
    mods = project_modules(root)
    for mod, path in mods.items():
        pkg = mod.split(".")[0]
        for target, names, line in imports_of(path, mod):
            top = target.split(".")[0]
            where = f"{path.relative_to(root)}:{line} imports {target}"
            resolved = [f"{target}.{n}" for n in names if f"{target}.{n}" in mods] or [target]
            bad += evaluate_violations(mod, resolved, where)
            if top in FORBIDDEN.get(pkg, ()):
                bad.append(f"{where} ({pkg} must not import {top})")
            if pkg == "rov_gym" and top in LEARNING_LIBS and mod not in SB3_ADAPTERS:
                bad.append(f"{where} (only rov_gym/sb3.py may import {top})")
            if top in PACKAGES and top != pkg:
                private = [n for n in names if n.startswith("_")]
                private += [p for p in target.split(".")[1:] if p.startswith("_") and p != "__main__"]
                if private:
                    bad.append(f"{where}: private name(s) {private} of another package")
    return bad


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_layers_point_one_way() -> None:
    assert layer_violations() == []


def test_no_import_cycles_between_files() -> None:
    assert cycles(import_graph()) == []


# ---- the checks above can fail: each is shown a deliberate violation in a scratch tree ----
def _scratch(tmp_path: Path, files: dict[str, str]) -> Path:
    for pkg in PACKAGES:
        (tmp_path / pkg).mkdir()
        (tmp_path / pkg / "__init__.py").write_text("")
    for rel, text in files.items():
        path = tmp_path / rel
        for parent in reversed(path.relative_to(tmp_path).parents[:-1]):
            (tmp_path / parent).mkdir(exist_ok=True)
            (tmp_path / parent / "__init__.py").touch()
        path.write_text(text)
    return tmp_path


@pytest.mark.parametrize("files, expected", [
    ({"rov_gym/env.py": "def f():\n    from agents import m4\n"}, "rov_gym must not import agents"),
    ({"rov_gym/env.py": "import stable_baselines3\n"}, "only rov_gym/sb3.py may import stable_baselines3"),
    ({"agents/residual.py": "def load():\n    import train.algos\n"}, "agents must not import train"),
    ({"evaluate/cli.py": "from train import sweep\n"}, "evaluate must not import train"),
    ({"train/sweep.py": "from evaluate.engine.policies import _split_top_level\n"}, "private name"),
    ({"evaluate/engine/ray_backend.py": "from evaluate.cli_common import integer_type\n"},
     "engine must not import cli_common"),
    ({"evaluate/output/writer.py": "def f():\n    from evaluate.studies import paper\n"},
     "output must not import studies"),
    ({"evaluate/metrics/tracking.py": "from evaluate.engine.runner import RunSpec\n"},
     "metrics must not import engine"),
    ({"evaluate/studies/paper.py": "from evaluate import cli\n"}, "studies must not import command line"),
    ({"evaluate/studies/learned.py": "from evaluate.runner import RunSpec\n"}, "alias evaluate.runner is for train"),
])
def test_layer_check_catches_violations(tmp_path: Path, files: dict[str, str], expected: str) -> None:
    root = _scratch(tmp_path, files)
    found = layer_violations(root)
    assert any(expected in v for v in found), found


def test_cycle_check_catches_a_function_local_cycle(tmp_path: Path) -> None:
    root = _scratch(tmp_path, {
        "evaluate/studies/robustness.py": "from evaluate.studies.robustness_report import write_study\n",
        "evaluate/studies/robustness_report.py": "def split():\n    from evaluate.studies.robustness import EXP_EX2\n",
    })
    assert cycles(import_graph(root)) == [["evaluate.studies.robustness", "evaluate.studies.robustness_report"]]


def test_train_may_use_the_aliases_and_same_layer_imports_pass(tmp_path: Path) -> None:
    root = _scratch(tmp_path, {"train/sweep.py": "from evaluate.runner import RunSpec\n",
                               "evaluate/studies/learned.py": "from evaluate.output import tables\n"
                                                              "from evaluate.studies import paper\n",
                               "evaluate/output/tables.py": "", "evaluate/studies/paper.py": ""})
    assert layer_violations(root) == []


def test_sb3_adapter_may_import_sb3(tmp_path: Path) -> None:
    root = _scratch(tmp_path, {"rov_gym/sb3.py": "from stable_baselines3.common.vec_env import VecEnv\n"})
    assert layer_violations(root) == []
