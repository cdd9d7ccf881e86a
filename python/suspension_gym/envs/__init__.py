"""The environments: single (:mod:`.single`, ``gym.make``) and vector (:mod:`.vector`,
``gym.make_vec``), what they share (:mod:`.facts`) and their rendering (:mod:`.render`)."""

from .single import SemiActiveFullCarEnv, SemiActiveHalfCarEnv, SemiActiveQuarterCarEnv, SemiActiveSuspensionEnv
from .vector import FullCarVectorEnv, HalfCarVectorEnv, QuarterCarVectorEnv, SemiActiveVectorEnv

__all__ = [
    "SemiActiveSuspensionEnv",
    "SemiActiveHalfCarEnv",
    "SemiActiveQuarterCarEnv",
    "SemiActiveFullCarEnv",
    "SemiActiveVectorEnv",
    "HalfCarVectorEnv",
    "QuarterCarVectorEnv",
    "FullCarVectorEnv",
]
