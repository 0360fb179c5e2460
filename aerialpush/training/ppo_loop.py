"""The PPO training loop: step a batched env with the learner's exploring actions; the learner
updates itself each time a rollout is complete (`PPO.observe`). It works on any env with
PushEnv's contract (`reset()`, `step(action)`, `obs_space`, flags, NEXT_STEP autoreset) and has
the surface of `Trainer` that a run's monitor reads (counters, episode statistics, metrics).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

from aerialpush.ppo.learner import PPO
from aerialpush.training.loop import Counters, EpisodeStats, MetricMeans


class PPOTrainer:
    """Owns the env's current observation and the counters; `run` steps until a step count, a
    wall-clock deadline or a stop request."""

    def __init__(self, env, learner: PPO):
        self.env, self.agent = env, learner
        self.counters = Counters()
        self.stats = EpisodeStats(env.num_envs)
        self.obs = {k: v.cpu() for k, v in env.reset().items()}
        self._metric_means = MetricMeans()  # since the last pop_metrics

    def collect(self) -> None:
        """One env step for every env; an update inside when it completes a rollout."""
        updates = self.agent.updates
        action = self.agent.observe(self.obs)
        if self.agent.updates != updates:
            self.counters.updates += 1
            self._metric_means.add(self.agent.last_metrics)
        self.obs = {k: v.cpu() for k, v in self.env.step(action).items()}
        self.stats.record(self.obs)
        self.counters.env_steps += self.env.num_envs
        self.counters.episodes += int(self.obs["is_last"].sum())

    def pop_metrics(self) -> dict[str, float]:
        """Each update metric averaged over the updates since the last call."""
        return self._metric_means.pop()

    def run(
        self,
        total_steps: int,
        deadline: float = math.inf,
        on_tick: Callable[[PPOTrainer], None] | None = None,
        should_stop: Callable[[], bool] = lambda: False,
    ) -> None:
        """Collect (and update) until `total_steps` env steps, the monotonic-clock `deadline`,
        or `should_stop()`."""
        while self.counters.env_steps < total_steps and not should_stop():
            if time.monotonic() >= deadline:
                break
            start = time.monotonic()
            self.collect()
            self.counters.seconds += time.monotonic() - start
            if on_tick is not None:
                on_tick(self)
