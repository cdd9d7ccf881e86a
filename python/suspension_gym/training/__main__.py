"""``python -m suspension_gym.training`` (the same as ``python -m suspension_gym.train``)."""

import sys

from .train import main

sys.exit(main())
