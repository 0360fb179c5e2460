"""The statistics of simulated identification trials, against hand-computed values (the trials
themselves run in the slow identify tests and bench/identify.py)."""

import math

import pytest
import torch

from aerialpush.identify.fit import IdentifyResult
from aerialpush.identify.trials import trial_statistics


def _result(friction: float, sigma: float, seconds: float) -> IdentifyResult:
    return IdentifyResult(
        friction=friction,
        friction_sigma=sigma,
        mass=0.5,
        mass_sigma=None,
        start_yaw=0.0,
        rms_error=0.001,
        noise_estimate=0.001,
        seconds=seconds,
        rollouts=10,
        env_seconds=1.0,
        guesses=((0.5, friction),),
        fitted=torch.zeros(3, 3),
    )


def test_trial_statistics_count_the_intervals_that_cover_the_truth():
    # errors +0.01 (sigma 0.02: covers), -0.03 (sigma 0.01: misses), +0.015 (sigma 0.02: covers)
    results = [_result(0.31, 0.02, 1.0), _result(0.27, 0.01, 2.0), _result(0.315, 0.02, 3.0)]
    stats = trial_statistics(results, 0.3)
    assert stats["count"] == 3
    assert stats["coverage_1sigma"] == pytest.approx(2 / 3)
    assert stats["max_abs_error"] == pytest.approx(0.03)
    assert stats["mean_error"] == pytest.approx(-0.005 / 3)
    assert stats["rms_error"] == pytest.approx(math.sqrt((0.01**2 + 0.03**2 + 0.015**2) / 3))
    assert stats["mean_sigma"] == pytest.approx(0.05 / 3)
    assert stats["mean_seconds"] == pytest.approx(2.0)
    assert stats["estimates"] == [0.31, 0.27, 0.315] and stats["sigmas"] == [0.02, 0.01, 0.02]
