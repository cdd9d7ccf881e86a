"""The environment over the network: a server of native vector envs behind dm_env_rpc
(:mod:`.server`; ``python -m suspension_gym.serve``, :mod:`.cli`) and its Gymnasium client
(:mod:`.client`), both on the protocol (:mod:`.protocol`) and its wire codec (:mod:`.wire`).
Requires the ``serve`` extra."""

from .. import extras

extras.require("suspension_gym.remote (the server and its client)", "grpc", "dm_env_rpc")

from .client import Connection, RemoteVectorEnv, ServerError, connect, make_vec  # noqa: E402
from .server import Server, ServerLimits, serve  # noqa: E402

__all__ = ["Connection", "RemoteVectorEnv", "Server", "ServerError", "ServerLimits", "connect", "make_vec", "serve"]
