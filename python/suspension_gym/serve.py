"""``python -m suspension_gym.serve``: the server's command line, :mod:`suspension_gym.remote.cli`, also under this path."""

import sys

from .extras import MissingExtraError

try:
    from .remote import cli as _module
except MissingExtraError as error:
    if __name__ == "__main__":
        sys.exit(f"python -m suspension_gym.serve: error: {error}")
    raise
from .remote.cli import *  # noqa: E402, F403

if __name__ == "__main__":
    _module.main()
sys.modules[__name__] = _module  # one module under both names
