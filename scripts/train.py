"""The ``train`` command: ``python -m scripts.train --help`` (the code is ``agents/train.py``)."""

from __future__ import annotations

import sys

from pushenv_agents.train import main

if __name__ == "__main__":
    sys.exit(main())
