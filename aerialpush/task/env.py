"""`PushEnv`: the batched push environment (torch tensors, Dreamer-style flags, NEXT_STEP autoreset).

    import aerialpush as ap
    env = ap.PushEnv(ap.EnvConfig(num_envs=32, task="alternating", depth=True, seed=0))
    obs = env.reset()          # dict of torch tensors
    obs = env.step(action)     # action: float tensor [N, 4] in [-1, 1]

The step that ends an episode returns its last observation with `is_last` (and `is_terminal` for a
true termination, not the time limit); the next `step` resets that env, ignores its action, and
returns `is_first` with reward 0.
"""

from __future__ import annotations

import math

import torch

from aerialpush.config import EnvConfig, env_ids, friction_values
from aerialpush.random_streams import RandomStreams, stream_keys
from aerialpush.sim.body_views import BODY_FIELDS, BODY_NAMES, BodyView, BodyViews
from aerialpush.sim.simulator import Simulator
from aerialpush.task.goals import GoalSampler
from aerialpush.task.logic import END_CAUSES, REWARD_TERMS, STATE_DIM, TaskKernels, task_params
from aerialpush.task.randomization import Randomizer

PRIVILEGED_PREFIX = "priv/"


def privileged_bodies(obs: dict[str, torch.Tensor]) -> BodyViews:
    """The true body states carried by an observation's `priv/...` entries."""
    parts = {
        body: BodyView(**{name: obs[f"{PRIVILEGED_PREFIX}{body}_{name}"] for name in BODY_FIELDS})
        for body in BODY_NAMES
    }
    return BodyViews(**parts)


class PushEnv:
    """N push-task episodes in lockstep on one `Simulator` (`env.sim`).

    Observation dict (all batch first): `state` [N, 16] float32 (docs/spec.md section 5), `depth` [N, 1, H, W]
    float32 in [0, 1] when enabled, `reward` [N] float32, `is_first`, `is_last`, `is_terminal` [N]
    bool, and `log/...` [N] float32 entries: `log/goals_completed` (this episode so far), one
    `log/reward_<term>` per reward term, `log/friction`, `log/episode_step`, and `log/end_cause`:
    on the step that ends an episode the index of its cause in `END_CAUSES` (0 otherwise).

    Privileged entries `priv/<body>_<field>` (vehicle and object pos [N, 3] m, quat [N, 4],
    vel [N, 3] m/s, omega [N, 3] rad/s, in W) and `priv/goal_xy` [N, 2] m are the true state for
    privileged baselines (the scripted pusher) and for rendering. Like `log/...` they are not part
    of `obs_space`: learners and replay never see them.

    Domain randomisation (`EnvConfig.randomization`, `env.randomizer`): per-env physical
    parameters (`env.sim.physical_params()`), action latency (`env.action_latency`) and start
    offsets drawn at each reset, noise on `state` and `depth` at each step; the rewards, the
    terminations and the `priv/...` entries always see the true state.
    """

    action_dim = 4

    def __init__(self, config: EnvConfig | None = None):
        self.config = config or EnvConfig()
        cfg = self.config
        self.num_envs = cfg.num_envs
        self.sim = Simulator(cfg.num_envs, cfg.sim, per_env_bodies=cfg.randomization.physical)
        self.device = self.sim.device
        self.sim.set_friction(torch.tensor(friction_values(cfg), dtype=self.sim.dtype))
        assets = self.sim.assets
        self._goals = GoalSampler(
            cfg,
            assets.table_top_size,
            assets.object_start[2],
            self.device,
            self.random_streams("goals", device="cpu"),
        )
        self._start_streams = self.random_streams("start", device="cpu")
        self.randomizer = Randomizer(cfg, self.sim, self.random_streams)
        self._goal_height = self._goal_heights()
        n, dev = cfg.num_envs, self.device
        self.goal_xy = torch.zeros(n, 2, device=dev)
        self.prev_object_xy = torch.zeros(n, 2, device=dev)
        self.goals_completed = torch.zeros(n, dtype=torch.int64, device=dev)
        # episode step, steps of vehicle contact, steps of the cube off the table: columns of
        # one int32 buffer (the task kernel updates it in place), named by views
        self._counters = torch.zeros(n, 3, dtype=torch.int32, device=dev)
        self.episode_step, self.contact_steps, self.off_table_steps = self._counters.unbind(1)
        # the task's per-step logic: the kernels of kernels/task_logic.py (the one implementation;
        # tests swap in their torch reference, which has the same two methods)
        params = task_params(cfg, assets.manipulator_origin, assets.table_top_z)
        self.task_logic = TaskKernels(n, params, dev)
        self._needs_reset = torch.ones(n, dtype=torch.bool, device=dev)
        self._depth_buf = (
            torch.zeros(n, 1, cfg.depth_size, cfg.depth_size, device=dev, dtype=self.sim.dtype)
            if cfg.depth
            else None
        )

    # ------------------------------------------------------------------ specs
    @property
    def obs_space(self) -> dict[str, tuple[tuple[int, ...], torch.dtype]]:
        """Name -> (per-env shape, dtype) of the model inputs and flags."""
        space = {
            "state": ((STATE_DIM,), torch.float32),
            "reward": ((), torch.float32),
            "is_first": ((), torch.bool),
            "is_last": ((), torch.bool),
            "is_terminal": ((), torch.bool),
        }
        if self.config.depth:
            size = self.config.depth_size
            space["depth"] = ((1, size, size), torch.float32)
        return space

    @property
    def act_space(self) -> tuple[tuple[int, ...], float, float]:
        """(shape, low, high) of one env's action."""
        return (self.action_dim,), -1.0, 1.0

    # ------------------------------------------------------------------ API
    def seed(self, seed: int) -> None:
        """Restart the random-goal (and start-bearing) streams from `seed` in place of the
        config's (the next resets draw from them)."""
        self._goals.streams = self.random_streams("goals", int(seed), device="cpu")
        self._start_streams = self.random_streams("start", int(seed), device="cpu")
        self.randomizer = Randomizer(
            self.config, self.sim, lambda purpose: self.random_streams(purpose, int(seed))
        )

    def random_streams(
        self, purpose: str, seed: int | None = None, device: torch.device | str | None = None
    ) -> RandomStreams:
        """One random stream per env for `purpose` ("goals", "policy", ...), keyed by (seed
        (default the config's), task, the env's friction, its `env_ids` entry): an env draws the
        same numbers whatever batch it runs in. On the env's device unless `device` is given."""
        cfg = self.config
        keys = stream_keys(
            cfg.seed if seed is None else seed,
            cfg.task,
            friction_values(cfg),
            env_ids(cfg),
            purpose,
        )
        return RandomStreams(keys, self.device if device is None else device)

    def reset(self, mask: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """Start new episodes in all envs (or where mask [N] is True); returns the observation."""
        mask = self._check_mask(mask)
        self._reset_envs(mask)
        self._needs_reset &= ~mask
        zeros = torch.zeros(self.num_envs, device=self.device)
        terms = {name: zeros for name in REWARD_TERMS}
        flags = torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
        return self._observe(zeros, terms, mask, flags, flags, zeros)

    def step(self, action: torch.Tensor) -> dict[str, torch.Tensor]:
        """Advance 0.1 s with action [N, 4] in [-1, 1] (clipped); see the class docstring."""
        action = self._check_action(action)
        resetting = self._needs_reset.clone()
        self.sim.command_action(self.randomizer.delay(action))
        self.sim.step(self.config.substeps_per_step)
        touch = self.sim.state_touch()
        self._reset_envs(resetting)
        live = ~resetting
        terms, obj_xy, done_goal, cause = self.task_logic.rewards_and_endings(
            self.sim.raw_state(), touch, self.goal_xy, self.prev_object_xy, live, self._counters
        )
        terms = terms.clone()  # the kernels' buffer is rewritten at the next step
        reward = terms.sum(-1)
        terms = dict(zip(REWARD_TERMS, terms.unbind(-1), strict=True))

        # completions switch the goal; the observation then refers to the new goal
        if done_goal.any():
            self.goals_completed += done_goal.long()
            new = self._goals.next(self.goal_xy[done_goal], obj_xy[done_goal], done_goal)
            self.goal_xy[done_goal] = new.to(self.goal_xy.dtype)

        last = cause > 0
        terminal = last & (cause != END_CAUSES.index("time_limit"))
        self._needs_reset = last
        obs = self._observe(reward, terms, resetting, last, terminal, cause)
        self.prev_object_xy = obj_xy.clone()
        return obs

    def state_dict(self) -> dict:
        """Where every env stands, copied: the simulator's state, the goals, the task's
        counters, which envs reset at the next step, and the random streams' draw counts.
        `load_state_dict` on an env of the same config continues exactly where this one was."""
        return {
            "sim": self.sim.state_dict(),
            "goal_xy": self.goal_xy.clone(),
            "prev_object_xy": self.prev_object_xy.clone(),
            "goals_completed": self.goals_completed.clone(),
            "counters": self._counters.clone(),
            "needs_reset": self._needs_reset.clone(),
            "goal_streams": self._goals.streams.state_dict(),
            "start_streams": self._start_streams.state_dict(),
            "randomization": self.randomizer.state_dict(),
        }

    def load_state_dict(self, state: dict) -> None:
        """Restore a `state_dict()` (an env of the same number of envs and precision)."""
        self.sim.load_state_dict(state["sim"])
        self._goal_height = self._goal_heights()  # follows the restored cube sizes
        for name in ("goal_xy", "prev_object_xy", "goals_completed"):
            getattr(self, name).copy_(state[name])
        self._counters.copy_(state["counters"])  # in place: the named views stay valid
        self._needs_reset = state["needs_reset"].to(self.device).clone()
        self._goals.streams.load_state_dict(state["goal_streams"])
        self._start_streams.load_state_dict(state["start_streams"])
        if "randomization" in state:  # absent in states saved before it existed
            self.randomizer.load_state_dict(state["randomization"])

    # ------------------------------------------------------------------ internals
    def _reset_envs(self, mask: torch.Tensor) -> None:
        if not mask.any():
            return
        self.randomizer.begin_episodes(mask)
        self.sim.reset(mask)
        self._goal_height = self._goal_heights()
        if self.config.start_bearing_spread > 0:
            self._spread_vehicle_start(mask)
        self.randomizer.perturb_start(mask)
        start_xy = self.sim.bodies().object.pos[mask, :2].float()
        self.goal_xy[mask] = self._goals.first(start_xy, mask).to(self.goal_xy.dtype)
        self.prev_object_xy[mask] = start_xy
        for counter in (
            self.goals_completed,
            self.episode_step,
            self.contact_steps,
            self.off_table_steps,
        ):
            counter[mask] = 0

    def _spread_vehicle_start(self, mask: torch.Tensor) -> None:
        """Move the masked envs' vehicles (just reset) to a start bearing about the cube's start
        (EnvConfig.start_bearing_spread), facing the cube."""
        start = self.sim.start_bodies()
        offset = (start.vehicle.pos[:2] - start.object.pos[:2]).float()
        radius, usual = float(offset.norm()), math.atan2(float(offset[1]), float(offset[0]))
        u = self._start_streams.uniform((1,), mask.cpu())[:, 0].to(self.device)
        bearing = usual + (2.0 * u - 1.0) * self.config.start_bearing_spread
        # from the reset state (its height follows the env's cube size)
        current = self.sim.bodies().vehicle
        pos, quat = current.pos.clone(), current.quat.clone()
        pos[mask, 0] = start.object.pos[0] + radius * torch.cos(bearing).to(pos.dtype)
        pos[mask, 1] = start.object.pos[1] + radius * torch.sin(bearing).to(pos.dtype)
        yaw = (bearing - usual).to(quat.dtype)  # the usual start faces the cube at yaw 0
        quat[mask] = 0.0
        quat[mask, 0], quat[mask, 3] = torch.cos(0.5 * yaw), torch.sin(0.5 * yaw)
        self.sim.set_state(mask, vehicle_pos=pos, vehicle_quat=quat)

    def _goal_heights(self) -> torch.Tensor:
        """[N] float32: each env's goal height, its cube's centre at rest on the table (the
        start height, raised by half the difference of its edge from the nominal one)."""
        edge = self.sim.physical_params()["object_edge"]
        nominal = 2.0 * self.sim.params.object_half[0]
        return (self._goals.goal_z + (edge - nominal) / 2.0).float()

    def _state_vector(self, first: torch.Tensor) -> torch.Tensor:
        """[N, 16] float32, a new tensor: the observation against the current goals."""
        return self.task_logic.observation(
            self.sim.raw_state(), self.goal_xy, self._goal_height, self.prev_object_xy, first
        )

    def _observe(self, reward, terms, first, last, terminal, cause) -> dict[str, torch.Tensor]:
        obs = {
            "state": self.randomizer.observe_state(self._state_vector(first)),
            "reward": reward.float(),
            "is_first": first.clone(),
            "is_last": last.clone(),
            "is_terminal": terminal.clone(),
            "log/goals_completed": self.goals_completed.float(),
            "log/friction": self.sim.friction.float(),
            "log/episode_step": self.episode_step.float(),
            "log/end_cause": cause.float(),
        }
        for name, value in terms.items():
            obs[f"log/reward_{name}"] = value.float()
        bodies = self.sim.bodies()
        for body in BODY_NAMES:
            for name in BODY_FIELDS:
                obs[f"{PRIVILEGED_PREFIX}{body}_{name}"] = getattr(
                    getattr(bodies, body), name
                ).clone()
        obs[f"{PRIVILEGED_PREFIX}goal_xy"] = self.goal_xy.clone()
        if self._depth_buf is not None:
            depth = self.sim.render_depth(self.config.depth_size, out=self._depth_buf).float()
            obs["depth"] = self.randomizer.observe_depth(depth.clone())
        return obs

    def _check_mask(self, mask) -> torch.Tensor:
        if mask is None:
            return torch.ones(self.num_envs, dtype=torch.bool, device=self.device)
        mask = torch.as_tensor(mask, device=self.device)
        if mask.shape != (self.num_envs,):
            raise ValueError(
                f"reset mask must have shape [{self.num_envs}], got {tuple(mask.shape)}"
            )
        return mask.bool()

    def _check_action(self, action) -> torch.Tensor:
        action = torch.as_tensor(action)
        if action.shape != (self.num_envs, self.action_dim):
            raise ValueError(
                f"action must have shape [{self.num_envs}, {self.action_dim}], got {tuple(action.shape)}"
            )
        if not action.is_floating_point():
            raise ValueError(f"action must be a float tensor, got dtype {action.dtype}")
        if not torch.isfinite(action).all():
            bad = (~torch.isfinite(action)).any(-1).nonzero().flatten().tolist()
            raise ValueError(f"action has non-finite values in envs {bad}")
        return action.to(device=self.device, dtype=self.sim.dtype)
