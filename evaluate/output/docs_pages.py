"""``python -m evaluate docs``: the Results pages of the documentation site, from the output directories of
the commands that measure them::

    python -m evaluate paper --out results/paper
    python -m evaluate learned --out results/learned
    python -m evaluate robustness --out results/robustness
    python -m evaluate docs paper=results/paper learned=results/learned robustness=results/robustness

Each ``NAME=DIR`` writes ``docs/results/NAME.md`` from the report in ``DIR`` (``report.md``, else the one
``*.md`` there, e.g. ``learned.md``) and copies the figures it shows into ``docs/results/NAME/``; links to the
other files of ``DIR`` (tables, series) become plain text naming the file. The page is marked as written by
this command, and only such a page is replaced: a page written by hand is refused, never overwritten.
"""

from __future__ import annotations

import argparse
import re
import shutil
import sys
from collections.abc import Sequence
from pathlib import Path

#: The first line of every page this command writes; a page without it is not replaced.
MARKER = "<!-- written by `python -m evaluate docs` from a command's output directory: regenerate, never edit -->"
DEFAULT_DOCS_DIR = Path("docs") / "results"
PAGE_NAME = re.compile(r"[a-z0-9][a-z0-9_-]*")
_IMAGE = re.compile(r"!\[(?P<text>[^\]]*)\]\((?P<target>[^)\s]+)\)")
_LINK = re.compile(r"(?<!!)\[(?P<text>[^\]]*)\]\((?P<target>[^)\s]+)\)")


def _is_local(target: str) -> bool:
    return not (target.startswith(("#", "/")) or re.match(r"[a-z][a-z0-9+.-]*:", target))


def report_file(out_dir: Path) -> Path:
    """The report of an output directory: ``report.md``, else its only Markdown file.

    Raises:
        ValueError: when ``out_dir`` is not a directory or holds no single report.
    """
    if not out_dir.is_dir():
        raise ValueError(f"output directory {str(out_dir)!r} does not exist (run the command that writes it first)")
    if (out_dir / "report.md").is_file():
        return out_dir / "report.md"
    pages = sorted(out_dir.glob("*.md"))
    if len(pages) != 1:
        raise ValueError(f"{str(out_dir)!r} has no report.md and {len(pages)} other Markdown files "
                         f"({[p.name for p in pages]}); expected exactly one report")
    return pages[0]


def render_page(name: str, report: Path) -> tuple[str, list[tuple[Path, Path]]]:
    """The page text for ``docs/results/<name>.md`` and the ``(source, relative destination)`` of each figure.

    Raises:
        ValueError: for a figure the report shows that is not in its directory.
    """
    base = report.parent
    figures: list[tuple[Path, Path]] = []

    def image(m: re.Match[str]) -> str:
        target = m["target"]
        if not _is_local(target):
            return m[0]
        source = base / target
        if not source.is_file():
            raise ValueError(f"{report} shows {target!r}, which is not in {str(base)!r}")
        dest = Path(name) / target
        figures.append((source, dest))
        return f"![{m['text']}]({dest.as_posix()})"

    def link(m: re.Match[str]) -> str:
        target = m["target"]
        return f"{m['text']} (`{target}` of the output directory)" if _is_local(target) else m[0]

    text = _LINK.sub(link, _IMAGE.sub(image, report.read_text(encoding="utf-8")))
    return f"{MARKER}\n\n{text.rstrip()}\n", figures


def write_page(name: str, out_dir: Path, docs_dir: Path = DEFAULT_DOCS_DIR) -> Path:
    """Write ``docs_dir/<name>.md`` and its figures from the report in ``out_dir``; returns the page's path.

    Raises:
        ValueError: for a page name outside ``[a-z0-9_-]``, a missing report or figure, or an existing page that
            this command did not write (it is left as it is).
    """
    if not PAGE_NAME.fullmatch(name) or name == "index":
        raise ValueError(f"page name must match {PAGE_NAME.pattern} and not be 'index', got {name!r}")
    page = docs_dir / f"{name}.md"
    if page.exists() and page.read_text(encoding="utf-8").splitlines()[:1] != [MARKER]:
        raise ValueError(f"{page} was not written by this command (no marker line); refusing to replace it")
    text, figures = render_page(name, report_file(out_dir))
    figure_dir = docs_dir / name
    staging = docs_dir / f".{name}.partial"
    shutil.rmtree(staging, ignore_errors=True)
    staging.mkdir(parents=True)
    for source, dest in figures:
        (staging / dest.relative_to(name)).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(source, staging / dest.relative_to(name))
    shutil.rmtree(figure_dir, ignore_errors=True)  # the figures of this command's earlier page only
    staging.rename(figure_dir)
    page.write_text(text, encoding="utf-8")
    return page


def _page_arg(value: str) -> tuple[str, Path]:
    name, sep, path = value.partition("=")
    if not sep or not name or not path:
        raise argparse.ArgumentTypeError(f"expected NAME=DIR (e.g. paper=results/paper), got {value!r}")
    return name, Path(path)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m evaluate docs", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("pages", nargs="+", type=_page_arg, metavar="NAME=DIR",
                        help="page name and the output directory of the command that measured it")
    parser.add_argument("--docs-dir", type=Path, default=DEFAULT_DOCS_DIR,
                        help=f"where the pages go (default {DEFAULT_DOCS_DIR})")
    args = parser.parse_args(argv)
    try:
        for name, out_dir in args.pages:
            print(f"wrote {write_page(name, out_dir, args.docs_dir)}")
    except ValueError as exc:
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
