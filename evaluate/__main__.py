"""``python -m evaluate`` and the ``rovtrack-evaluate`` console script."""

from __future__ import annotations

import sys

from evaluate.cli import main

if __name__ == "__main__":
    sys.exit(main())
