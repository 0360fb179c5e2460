"""The training loops. `TrainingLoop` is the skeleton both learners share: it owns the env's
current observation, the counters, the episode statistics and the update metrics, and `run`
repeats `step()` (one env step for every env, and whatever updates it pays for) until a step
count, a wall-clock deadline or a stop request. `Trainer` is DreamerV3's: it collects experience
into replay and every `train_every` env steps updates the agent on replayed sequences (PPO's is
ppo_loop.py). They work on any env with PushEnv's contract (`reset()`, `step(action)`,
`obs_space`, flags, NEXT_STEP autoreset).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import torch

from aerialpush.agent.replay import SequenceReplay

ActionSource = Callable[[dict[str, torch.Tensor]], torch.Tensor]


class MetricMeans:
    """Per-key running sums of update metrics (floats, or 0-dim tensors on the learner's device,
    summed there without a host synchronisation); `pop()` returns each metric averaged over the
    updates that reported a finite value since the last pop (a metric only some updates report,
    as NaN in the others, is averaged over those), read from the device once."""

    def __init__(self):
        self._sums: dict[str, tuple[torch.Tensor, torch.Tensor]] = {}

    def add(self, metrics: dict[str, float | torch.Tensor]) -> None:
        for key, value in metrics.items():
            value = torch.as_tensor(value).detach().to(torch.float64)
            finite = torch.isfinite(value)
            total, count = self._sums.get(key, (0.0, 0))
            self._sums[key] = (total + torch.where(finite, value, 0.0), count + finite.long())

    def pop(self) -> dict[str, float]:
        keys = list(self._sums)
        if not keys:
            return {}
        totals = torch.stack([self._sums[k][0].cpu() for k in keys]).tolist()
        counts = torch.stack([self._sums[k][1].cpu() for k in keys]).tolist()
        self._sums = {}
        return {
            key: total / count
            for key, total, count in zip(keys, totals, counts, strict=True)
            if count > 0
        }


@dataclass
class Counters:
    """Progress of a run; saved in every checkpoint."""

    env_steps: int = 0  # summed over envs, prefill included
    updates: int = 0
    episodes: int = 0
    seconds: float = 0.0  # wall-clock time spent in `run`, across resumes
    evaluated_steps: int = 0  # env steps at the last periodic evaluation (0: none yet)


@dataclass
class EpisodeStats:
    """Per-env running sums; a finished episode's return, length, goal count and ending (the
    env's `log/end_cause` index, where it reports one) go to `finished`."""

    num_envs: int
    returns: torch.Tensor = field(init=False)
    lengths: torch.Tensor = field(init=False)
    finished: list[dict[str, float]] = field(default_factory=list)

    def __post_init__(self):
        self.returns = torch.zeros(self.num_envs)
        self.lengths = torch.zeros(self.num_envs, dtype=torch.int64)

    def reset(self) -> None:
        self.returns.zero_()
        self.lengths.zero_()

    def record(self, obs: dict[str, torch.Tensor]) -> None:
        first = obs["is_first"].bool()
        self.returns = torch.where(first, 0.0, self.returns + obs["reward"].float())
        self.lengths = torch.where(first, 0, self.lengths + 1)
        for i in torch.nonzero(obs["is_last"].bool()).flatten().tolist():
            episode = {"return": float(self.returns[i]), "length": int(self.lengths[i])}
            if "log/goals_completed" in obs:
                episode["goals"] = float(obs["log/goals_completed"][i])
            if "log/end_cause" in obs:
                episode["end_cause"] = int(obs["log/end_cause"][i])
            self.finished.append(episode)

    def pop(self) -> list[dict[str, float]]:
        out, self.finished = self.finished, []
        return out


def _to_cpu(obs: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """Replay and statistics live on the CPU whatever device the env runs on."""
    return {k: v.cpu() for k, v in obs.items()}


class TrainingLoop:
    """What every learner's loop has: `env`, `agent`, the current observation `obs` (on the
    CPU), `counters`, `stats` (finished episodes), the update metrics since `pop_metrics`, and
    `replay` (None for a learner without one). Subclasses define `step`."""

    replay: SequenceReplay | None = None

    def __init__(self, env, agent):
        self.env, self.agent = env, agent
        self.counters = Counters()
        self.stats = EpisodeStats(env.num_envs)
        self.obs = _to_cpu(env.reset())
        self._metric_means = MetricMeans()  # since the last pop_metrics

    def step(self) -> None:
        """One env step for every env, with the learner's actions, and the updates it pays for."""
        raise NotImplementedError

    def state_dict(self) -> dict:
        """Where the loop stands between two steps, for a resume that continues exactly as an
        uninterrupted run would: the current observation, the running episode sums, the env's
        state (`env.state_dict()`) and torch's global random state (the agent's samples).
        Subclasses add their own parts. Tensors and plain containers only."""
        state = {
            "obs": dict(self.obs),
            "episode_returns": self.stats.returns.clone(),
            "episode_lengths": self.stats.lengths.clone(),
            "env": self.env.state_dict(),
            "torch_rng": torch.get_rng_state(),
        }
        if torch.cuda.is_available() and torch.cuda.is_initialized():
            state["cuda_rng"] = torch.cuda.get_rng_state_all()
        return state

    def load_state_dict(self, state: dict) -> None:
        """Restore a `state_dict()` of a loop over the same env and learner configuration."""
        self.obs = dict(state["obs"])
        self.stats.returns = state["episode_returns"].clone()
        self.stats.lengths = state["episode_lengths"].clone()
        self.env.load_state_dict(state["env"])
        torch.set_rng_state(state["torch_rng"])
        if "cuda_rng" in state and torch.cuda.is_available():
            torch.cuda.set_rng_state_all(state["cuda_rng"])

    def _advance(self, action: torch.Tensor) -> None:
        """Step the env with `action` [N, A]; count the steps and record finished episodes."""
        self.obs = _to_cpu(self.env.step(action))
        self.stats.record(self.obs)
        self.counters.env_steps += self.env.num_envs
        self.counters.episodes += int(self.obs["is_last"].sum())

    def _count_update(self, metrics: dict[str, float | torch.Tensor]) -> None:
        self._metric_means.add(metrics)
        self.counters.updates += 1

    def pop_metrics(self) -> dict[str, float]:
        """Each update metric averaged over the updates since the last call (a metric that only
        some updates report, such as the reward head at completion steps, over those)."""
        return self._metric_means.pop()

    def run(
        self,
        total_steps: int,
        deadline: float = math.inf,
        on_tick: Callable[[TrainingLoop], None] | None = None,
        should_stop: Callable[[], bool] = lambda: False,
    ) -> None:
        """`step()` until `total_steps` env steps, the monotonic-clock `deadline`, or
        `should_stop()`; `on_tick(self)` after each."""
        while self.counters.env_steps < total_steps and not should_stop():
            if time.monotonic() >= deadline:
                break
            start = time.monotonic()
            self.step()
            self.counters.seconds += time.monotonic() - start
            if on_tick is not None:
                on_tick(self)


class Trainer(TrainingLoop):
    """DreamerV3's loop, for any agent with Dreamer's surface (`act`, `train_step`,
    `action_dim`): collect into replay, update once per `train_every` env steps.

    replay_keys: the observation entries stored (the agent's inputs and the flags); each replay
    step is (o_t, a_{t-1}) with a zero action on `is_first` steps.
    """

    def __init__(
        self,
        env,
        agent,
        replay: SequenceReplay,
        batch: int,
        seq_len: int,
        train_every: int,
        generator: torch.Generator | None = None,
    ):
        super().__init__(env, agent)
        self.replay = replay
        self.batch, self.seq_len, self.train_every = batch, seq_len, train_every
        self.generator = generator
        self.prev_action = torch.zeros(env.num_envs, agent.action_dim)
        self.update_credit = 0.0  # env steps collected but not yet paid for with updates
        self.last_metrics: dict[str, torch.Tensor] = {}

    def state_dict(self) -> dict:
        """The base loop's state, plus the previous actions, the update credit, the replay
        sampler's random state, the acting policy's recurrent state and the replay's write
        position (to check, at a resume, that the replay file belongs to this state)."""
        actor = self.agent.actor
        return {
            **super().state_dict(),
            "prev_action": self.prev_action.clone(),
            "update_credit": self.update_credit,
            "generator": None if self.generator is None else self.generator.get_state(),
            "actor_state": {k: v.clone() for k, v in actor.state.items()},
            "actor_prev_action": actor.prev_action.clone(),
            "replay_position": [self.replay.cursor, self.replay.count],
        }

    def load_state_dict(self, state: dict) -> None:
        position = [self.replay.cursor, self.replay.count]
        if list(state["replay_position"]) != position:
            raise ValueError(
                f"the replay (write position {position}) is not the one this loop state was "
                f"saved with ({list(state['replay_position'])})"
            )
        super().load_state_dict(state)
        self.prev_action = state["prev_action"].clone()
        self.update_credit = float(state["update_credit"])
        if state["generator"] is not None and self.generator is not None:
            self.generator.set_state(state["generator"])
        actor = self.agent.actor
        actor.state = {k: v.to(self.agent.device) for k, v in state["actor_state"].items()}
        actor.prev_action = state["actor_prev_action"].to(self.agent.device)

    def collect(self, source: ActionSource | None = None) -> None:
        """Store the current observation, act (with the agent unless `source` is given), step."""
        self.replay.add(
            {
                **{k: self.obs[k] for k in self.replay.data if k != "action"},
                "action": self.prev_action,
            }
        )
        action = self.agent.act(self.obs) if source is None else source(self.obs)
        self._advance(action)
        # the action that led to each new observation (zero where the env was reset)
        self.prev_action = torch.where(self.obs["is_first"][:, None].bool(), 0.0, action.cpu())

    def prefill(self, steps: int, source: ActionSource) -> None:
        """Collect `steps` env steps (summed over envs) with another policy, no updates; then
        start fresh episodes, so that training statistics count only the agent's own."""
        while self.counters.env_steps < steps:
            self.collect(source)
        self.obs = _to_cpu(self.env.reset())
        self.prev_action.zero_()
        self.stats.reset()

    def update(self) -> dict[str, torch.Tensor]:
        """One update on a replayed batch; its metrics as the agent returns them (0-dim tensors
        for DreamerV3, NaN where not reported)."""
        batch = self.replay.sample(self.batch, self.seq_len, self.generator)
        self.last_metrics = self.agent.train_step(batch)
        self._count_update(self.last_metrics)
        return self.last_metrics

    def step(self) -> None:
        """Collect with the agent; update once per `train_every` env steps (summed over envs)
        once replay holds a sequence."""
        self.collect()
        self.update_credit += self.env.num_envs / self.train_every
        if self.replay.count >= self.seq_len:
            while self.update_credit >= 1.0:
                self.update()
                self.update_credit -= 1.0
