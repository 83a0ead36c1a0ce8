"""The ``train`` command: ``python -m scripts.train --help`` (the code is ``agents/train.py``).

The agents layer trains and reports its own bad input and Ctrl-C; here, as for every command, a
closed stdout pipe ends it quietly and a full disk in one line (``scripts.cli.exit_code``).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from pushenv_agents import train as _train

from .cli import exit_code


def main(argv: Sequence[str] | None = None) -> int:
    """``pushenv-train``: ``pushenv_agents.train.main``'s exit codes, 141 on a closed stdout pipe
    and 1 on a full disk."""
    return exit_code(lambda: _train.main(argv), kept=None, bad_input=())


if __name__ == "__main__":
    sys.exit(main())
