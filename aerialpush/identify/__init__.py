"""Identification of the table's friction (and the object's mass) from an observed push, by
gradient descent through the differentiable rollout (`aerialpush.diff.rollout_push`).

`simulate_observation(mu)` makes a push with the documented `PushProfile`; `load_observation`
reads one from CSV or NPZ (`COLUMNS`); `identify(observation)` returns an `IdentifyResult`.
"""

from aerialpush.identify.fit import (
    IdentifyConfig,
    IdentifyResult,
    identify,
    simulate_observation,
)
from aerialpush.identify.observation import (
    COLUMNS,
    ObservationError,
    PushObservation,
    load_observation,
    save_observation,
)
from aerialpush.identify.profile import PushProfile

__all__ = [
    "COLUMNS",
    "IdentifyConfig",
    "IdentifyResult",
    "ObservationError",
    "PushObservation",
    "PushProfile",
    "identify",
    "load_observation",
    "save_observation",
    "simulate_observation",
]
