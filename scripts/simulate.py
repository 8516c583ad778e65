#!/usr/bin/env python3
"""Wrapper: python scripts/simulate.py --scenario office --out data/sim (see mmsim/cli.py)."""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from mmsim.cli import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main())
