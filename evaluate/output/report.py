"""The ``report.md`` of an ordinary run: the saved models' files, every group's tables and its figures.

A study writes its own report (e.g. :mod:`evaluate.studies.paper_report`) and hands it to
:func:`evaluate.output.writer.write_outputs`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

from evaluate.engine.runner import RunResult
from evaluate.output import tables


def figure_link(path: Path | None, out_dir: Path, caption: str) -> str:
    """A Markdown image of ``path`` relative to the report in ``out_dir`` (``""`` without a figure)."""
    if path is None:
        return ""
    return f"![{caption}]({path.relative_to(out_dir).as_posix()})"


def saved_models_section(results: Sequence[RunResult]) -> str:
    """Which model file and which normalisation statistics each saved SB3 model ran with (or that none was
    found), and the warnings its loader raised (``agents.sb3_policy``); ``""`` without saved models."""
    lines = []
    for r in results:
        if r.policy.get("kind") != "sb3":
            continue
        p = r.policy.get("params", {})
        lines.append(f"- **{r.label}** ({r.spec.variant_name}): {p.get('algorithm', '?')} model "
                     f"`{p.get('model_file')}` ({p.get('layout')} layout"
                     + (f", which={p['which']}" if p.get("which") else "") + f"); statistics: {p.get('statistics')}.")
        lines += [f"  - **Warning:** {w}" for w in p.get("warnings", [])]
    if not lines:
        return ""
    return "## Saved models\n\n" + "\n".join(lines)


def run_report(results: Sequence[RunResult], figures: Mapping[tuple[str, str], dict[str, Path]], out_dir: Path,
               header: str) -> str:
    """Report of an ordinary run: the saved models' files, the tables of every group and its figures."""
    parts = [header]
    models = saved_models_section(results)
    if models:
        parts.append(models)
    for (exp, var), rs in tables.groups(results).items():
        parts.append(f"## {exp} / {var}\n\n" + tables.markdown_group(rs, 3))
        figs = figures.get((exp, var), {})
        shown = [figure_link(p, out_dir, f"{var} {k}") for k, p in figs.items()]
        if shown:
            parts.append("\n\n".join(shown))
    return "\n\n".join(parts) + "\n"
