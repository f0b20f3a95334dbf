"""MkDocs hook: render each jupytext notebook ``docs/tutorials/*.py`` (percent format) as a page.

The script stays the one source (``tests/test_tutorial.py`` runs it); the page ``tutorials/<name>.md`` is
generated from it at build time: Markdown cells as text, code cells as Python blocks. The script itself is
published beside the page for download.
"""

from __future__ import annotations

from pathlib import Path

import jupytext
from mkdocs.structure.files import File, Files


def notebook_markdown(script: Path) -> str:
    """The Markdown of a percent-format script: Markdown cells verbatim, code cells fenced as Python."""
    notebook = jupytext.read(script, fmt="py:percent")
    parts = []
    for cell in notebook.cells:
        if cell.cell_type == "markdown":
            parts.append(cell.source)
        elif cell.source.strip():
            parts.append(f"```python\n{cell.source}\n```")
    parts.append(f"[Download the script]({script.name}) (`{script.name}`).")
    return "\n\n".join(parts) + "\n"


def on_files(files: Files, config) -> Files:  # noqa: ANN001 - MkDocs' hook signature
    docs = Path(config["docs_dir"])
    for script in sorted((docs / "tutorials").glob("*.py")):
        uri = f"tutorials/{script.stem}.md"
        if files.get_file_from_path(uri) is None:
            files.append(File.generated(config, uri, content=notebook_markdown(script)))
    return files
