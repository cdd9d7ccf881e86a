"""``python -m suspension_gym.remote`` (the same as ``python -m suspension_gym.serve``)."""

from .cli import main

main()
