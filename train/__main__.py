"""``python -m train`` / ``rovtrack-train``: one training run (:mod:`train.cli`), or a sweep with ``--sweep``
(:mod:`train.sweep`). This entry point only dispatches, so that the sweep can read the training command line
(``train.cli.build_parser``) without an import cycle."""

from __future__ import annotations

import os
import sys


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if "--sweep" in argv:  # python -m train --sweep ... == python -m train.sweep ...
        from train.sweep import main as sweep_main

        return sweep_main([a for a in argv if a != "--sweep"])
    from train.cli import main as train_main

    return train_main(argv)


if __name__ == "__main__":
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    sys.exit(main())
