"""Simulated identification trials: the documented push at a known friction, observed with
independent noise draws (seed, seed + 1, ...), each identified on its own; and how the
estimates scatter about the truth and how often their 1-sigma intervals cover it
(`aerialpush identify --simulate MU --trials K`, bench/identify.py)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from aerialpush.identify.fit import IdentifyConfig, IdentifyResult, identify, simulate_observation
from aerialpush.identify.observation import PushObservation
from aerialpush.sim.assets import SceneAssets


@dataclass(frozen=True)
class Trial:
    """One simulated push and its identification."""

    observation: PushObservation
    result: IdentifyResult


def simulated_trials(
    friction: float,
    count: int,
    noise: float = 0.0,
    seed: int = 0,
    mass: float | None = None,
    config: IdentifyConfig | None = None,
    assets: SceneAssets | None = None,
    on_trial: Callable[[Trial], None] | None = None,
) -> list[Trial]:
    """`count` trials at `friction` (and object mass kg, default the assets'), noise m on the
    observed positions from seeds seed .. seed + count - 1; `on_trial` sees each as it ends."""
    trials = []
    for k in range(count):
        seen = simulate_observation(friction, mass, noise, seed + k, assets=assets)
        trials.append(Trial(seen, identify(seen, config, assets)))
        if on_trial is not None:
            on_trial(trials[-1])
    return trials


def trial_statistics(results: list[IdentifyResult], true_friction: float) -> dict:
    """The friction estimates against the truth: their count, the fraction whose 1-sigma
    interval covers it, the largest |error|, the mean and rms error, the mean sigma, the mean
    seconds per fit, and every estimate and sigma."""
    errors = [r.friction - true_friction for r in results]
    hits = [abs(e) <= r.friction_sigma for e, r in zip(errors, results, strict=True)]
    n = len(results)
    return {
        "count": n,
        "coverage_1sigma": sum(hits) / n,
        "max_abs_error": max(abs(e) for e in errors),
        "mean_error": sum(errors) / n,
        "rms_error": math.sqrt(sum(e * e for e in errors) / n),
        "mean_sigma": sum(r.friction_sigma for r in results) / n,
        "mean_seconds": sum(r.seconds for r in results) / n,
        "estimates": [r.friction for r in results],
        "sigmas": [r.friction_sigma for r in results],
    }
