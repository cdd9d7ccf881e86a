"""Residual policies on a law: :mod:`suspension_gym.policies.residual` under the path the docs use."""

import sys

from .policies import residual as _module
from .policies.residual import *  # noqa: F403

sys.modules[__name__] = _module  # one module under both names
