"""The PPO training loop: step a batched env with the learner's exploring actions; the learner
updates itself each time a rollout is complete (`PPO.observe`)."""

from __future__ import annotations

from aerialpush.ppo.learner import PPO
from aerialpush.training.loop import TrainingLoop


class PPOTrainer(TrainingLoop):
    """PPO's loop: no replay (the learner keeps its own rollout)."""

    def __init__(self, env, learner: PPO):
        super().__init__(env, learner)

    def state_dict(self) -> dict:
        """The base loop's state, plus the learner's rollout so far and its minibatch stream."""
        return {
            **super().state_dict(),
            "rollout": self.agent.rollout.state_dict(),
            "generator": self.agent.generator.get_state(),
        }

    def load_state_dict(self, state: dict) -> None:
        super().load_state_dict(state)
        self.agent.rollout.load_state_dict(state["rollout"])
        self.agent.generator.set_state(state["generator"])

    def step(self) -> None:
        """One env step for every env; an update inside when it completes a rollout."""
        updates = self.agent.updates
        action = self.agent.observe(self.obs)
        if self.agent.updates != updates:
            self._count_update(self.agent.last_metrics)
        self._advance(action)
