"""The served protocol: dm_env_rpc's Environment service, the uids of the step's tensors, the
settings a world and a reset take, the properties, the token and the defaults. Server and client
both read it; the docs' server page describes it."""

from __future__ import annotations

from google.rpc import error_details_pb2, status_pb2

from .. import ENV_IDS as _MODEL_ENV_IDS
from ..envs.facts import ENGINE_FACTS

#: Loopback: the server is reachable from this machine only unless told otherwise.
DEFAULT_HOST = "127.0.0.1"

DEFAULT_PORT = 50051

#: Environment variable holding the shared token (keeps it out of the process list).
TOKEN_ENV_VAR = "SUSPENSION_GYM_TOKEN"

#: The gRPC metadata key of the token; the value is ``"Bearer <token>"``.
TOKEN_METADATA_KEY = "authorization"

#: Environment ids a world may be created with (nothing else registered in gymnasium is served).
ENV_IDS = tuple(_MODEL_ENV_IDS.values())

#: ``google.rpc.ErrorInfo`` domain and reasons attached to error statuses, for clients that map
#: errors onto exception types (:mod:`suspension_gym.remote` does).
ERROR_DOMAIN = "suspension_gym"

REASON_UNEXPECTED_KEYWORD = "UNEXPECTED_KEYWORD"

#: The dm_env_rpc gRPC service and its one method.
SERVICE_NAME = "dm_env_rpc.v1.Environment"

PROCESS_METHOD = f"/{SERVICE_NAME}/Process"

ACTION_UID = 1

ACTION_NAME = "action"

OBSERVATION_UID, REWARD_UID, DISCOUNT_UID, TERMINATED_UID, TRUNCATED_UID, EPISODE_ENDED_UID = 1, 2, 3, 4, 5, 6

FINAL_OBSERVATION_UID = 7

#: Episode metric j has uid ``EPISODE_METRIC_UID0 + j`` and name ``"episode." + info_names[j]``.
EPISODE_METRIC_UID0 = 100

EPISODE_METRIC_PREFIX = "episode."

#: CreateWorld settings the server reads itself; every other setting is an environment keyword.
WORLD_SETTINGS = ("env_id", "num_envs", "seed")

RESET_SETTINGS = ("seed", "reset_mask")

RESET_WORLD_SETTINGS = ("seed",)

#: Properties that may be None (served as an empty array, read back as None).
OPTIONAL_PROPERTIES = ("mr_force_scale",)

#: Engine facts not served: the layout object (its names are ``observation_names``) and the
#: names of the randomised parameters (the reset info carries their values).
UNSERVED_FACTS = ("observation_layout", "parameter_names")

#: Attributes of the vector env served as read-only properties (those the env has).
PROPERTY_ATTRIBUTES = (*(name for name in ENGINE_FACTS if name not in UNSERVED_FACTS), "num_threads")

#: The one property read at the time of the request: the physical state of every sub-environment.
STATE_PROPERTY = "state"


class RequestError(Exception):
    """A request the server refuses: answered as a dm_env_rpc error status with ``code`` (a
    ``google.rpc.Code``) and a message naming the problem; nothing has changed."""

    def __init__(self, code: int, message: str, reason: str | None = None) -> None:
        super().__init__(message)
        self.code = code
        self.message = message
        self.reason = reason

    def status(self) -> status_pb2.Status:
        status = status_pb2.Status(code=self.code, message=self.message)
        if self.reason is not None:
            status.details.add().Pack(error_details_pb2.ErrorInfo(reason=self.reason, domain=ERROR_DOMAIN))
        return status
