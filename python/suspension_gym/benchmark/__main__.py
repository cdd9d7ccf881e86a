"""``python -m suspension_gym.benchmark``."""

import sys

from .cli import main

sys.exit(main())
