"""The environment over the network: a server of native vector envs behind dm_env_rpc
(:mod:`.server`; ``python -m suspension_gym.serve``, :mod:`.cli`) and its Gymnasium client
(:mod:`.client`), both on the protocol (:mod:`.protocol`) and its wire codec (:mod:`.wire`).
Requires the ``serve`` extra."""

from .client import Connection, RemoteVectorEnv, ServerError, connect, make_vec
from .server import Server, ServerLimits, serve

__all__ = ["Connection", "RemoteVectorEnv", "Server", "ServerError", "ServerLimits", "connect", "make_vec", "serve"]
