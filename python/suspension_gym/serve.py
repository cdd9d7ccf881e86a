"""``python -m suspension_gym.serve``: the server's command line, :mod:`suspension_gym.remote.cli`, also under this path."""

import sys

from .remote import cli as _module
from .remote.cli import *  # noqa: F403

if __name__ == "__main__":
    _module.main()
sys.modules[__name__] = _module  # one module under both names
