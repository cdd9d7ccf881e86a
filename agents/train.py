#!/usr/bin/env python3
"""Train an agent: the same as ``python -m suspension_gym.train`` (see its --help)."""
import sys

from suspension_gym.train import main

if __name__ == "__main__":
    sys.exit(main())
