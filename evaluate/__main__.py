"""``python -m evaluate`` and the ``rovtrack-evaluate`` console script."""

from __future__ import annotations

import sys

from evaluate._name_clash import check_name_clash

# Again here: where Hugging Face's evaluate was installed over this package, its __init__ runs instead of ours.
check_name_clash()

from evaluate.cli import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main())
