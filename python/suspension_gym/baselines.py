"""The classical semi-active laws: :mod:`suspension_gym.policies.baselines` under the path the docs use."""

import sys

from .policies import baselines as _module
from .policies.baselines import *  # noqa: F403

sys.modules[__name__] = _module  # one module under both names
