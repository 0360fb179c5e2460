"""`Randomizer`: a PushEnv's domain randomisation (`EnvConfig.randomization`, docs/spec.md
section 7). At each reset of an env: its physical parameters (the simulator's per-env bodies),
its action latency and its start offsets, from one draw of its "randomization" stream; at each
step: noise on its observation (`state`, stream "obs_noise") and on its depth image (stream
"depth_noise"). Every stream is the env's own (keyed by what the env is, not where it sits in a
batch), so an env's draws do not depend on the batch it runs in. With everything off it draws
nothing and changes nothing.
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from aerialpush.config import HOVER_ACTION, EnvConfig
from aerialpush.random_streams import RandomStreams
from aerialpush.sim.simulator import Simulator

# the columns of one reset's draw (NUM_SLOTS uniforms per env, whatever is on, so that turning
# one part on does not change another's values)
SLOTS = {
    "object_mass": 0,
    "object_edge": 1,
    "vehicle_mass": 2,
    "thrust_scale": 3,
    "motor_time_constant": 4,
    "action_latency": 5,
    "vehicle_start_x": 6,
    "vehicle_start_y": 7,
    "vehicle_start_yaw": 8,
    "object_start_x": 9,
    "object_start_y": 10,
    "object_start_yaw": 11,
}
NUM_SLOTS = 16


class Randomizer:
    """Draws and applies `config.randomization` for the N envs of `sim`.

    streams(purpose) -> RandomStreams gives the envs' streams of one purpose (PushEnv's
    `random_streams`)."""

    def __init__(self, config: EnvConfig, sim: Simulator, streams: Callable[[str], RandomStreams]):
        self.config = config.randomization
        self.sim = sim
        self.num_envs = n = config.num_envs
        self.device = sim.device
        self.reset_streams = streams("randomization")
        self.obs_streams = streams("obs_noise")
        self.depth_streams = streams("depth_noise")
        self._draws = torch.zeros(n, NUM_SLOTS, dtype=torch.float64, device=self.device)
        self.latency = torch.zeros(n, dtype=torch.long, device=self.device)  # control steps
        depth_queue = self.config.action_latency[1] + 1
        hover = torch.tensor(HOVER_ACTION, dtype=sim.dtype, device=self.device)
        self._hover = hover
        # queue[:, k]: the action given k steps ago (k = 0: this step's)
        self._queue = hover.repeat(n, depth_queue, 1)
        std = self.config.obs_noise_std
        self._obs_std = torch.tensor(std, device=self.device) if std else None

    # ------------------------------------------------------------------ at a reset
    def begin_episodes(self, mask: torch.Tensor) -> None:
        """Before the simulator resets the envs of mask [N] bool: draw their parameters, set
        the physical ones and latencies, fill their action queues with the hover action."""
        cfg = self.config
        if not cfg.per_reset or not bool(mask.any()):
            return
        u = self.reset_streams.uniform((NUM_SLOTS,), mask).to(self.device, torch.float64)
        self._draws[mask] = u
        values = {}
        current = self.sim.physical_params()
        for name in cfg.PHYSICAL:
            bounds = getattr(cfg, name)
            if bounds is not None:
                low, high = bounds
                current[name][mask] = low + u[:, SLOTS[name]] * (high - low)
                values[name] = current[name]
        if values:
            self.sim.set_physical_params(mask, **values)
        low, high = cfg.action_latency
        steps = low + torch.floor(u[:, SLOTS["action_latency"]] * (high - low + 1)).long()
        self.latency[mask] = steps.clamp(low, high)
        self._queue[mask] = self._hover

    def perturb_start(self, mask: torch.Tensor) -> None:
        """After the reset of the envs of mask: offset their vehicle's and cube's start positions
        (x, y) and headings by the drawn amounts."""
        cfg = self.config
        if not cfg.start_offsets or not bool(mask.any()):
            return
        u = self._draws[mask]
        bodies = self.sim.bodies()
        changes = {}
        for body in ("vehicle", "object"):
            half_xy = getattr(cfg, f"{body}_start_xy")
            half_yaw = getattr(cfg, f"{body}_start_yaw")
            view = getattr(bodies, body)
            pos, quat = view.pos.clone(), view.quat.clone()
            offset = torch.stack(
                [u[:, SLOTS[f"{body}_start_x"]], u[:, SLOTS[f"{body}_start_y"]]], -1
            )
            pos[mask, :2] += ((2.0 * offset - 1.0) * half_xy).to(pos.dtype)
            yaw = (2.0 * u[:, SLOTS[f"{body}_start_yaw"]] - 1.0) * half_yaw
            quat[mask] = _yawed(quat[mask].double(), yaw).to(quat.dtype)
            changes[f"{body}_pos"], changes[f"{body}_quat"] = pos, quat
        self.sim.set_state(mask, **changes)

    # ------------------------------------------------------------------ at a step
    def delay(self, action: torch.Tensor) -> torch.Tensor:
        """The action [N, 4] to apply this step: the one given `latency` steps ago (action
        itself without latency)."""
        if self._queue.shape[1] == 1:
            return action
        self._queue = torch.cat([action[:, None].to(self._queue.dtype), self._queue[:, :-1]], 1)
        return self._queue[torch.arange(self.num_envs, device=self.device), self.latency]

    def observe_state(self, state: torch.Tensor) -> torch.Tensor:
        """The policy's state vector [N, 16]: state plus Gaussian noise of obs_noise_std."""
        if self._obs_std is None:
            return state
        noise = self.obs_streams.normal((state.shape[1],)).to(state.device)
        return state + noise * self._obs_std.to(state.dtype)

    def observe_depth(self, depth: torch.Tensor) -> torch.Tensor:
        """The policy's depth images [N, 1, H, W] (z / far in [0, 1], 0 nearer than near):
        Gaussian range noise of depth_noise_std m on every pixel with a return in range
        (clipped to [0, 1], 0 where it falls nearer than near), then dropout: a fraction
        depth_dropout of the pixels set to 0, as a camera reports a pixel without a return."""
        cfg = self.config
        if cfg.depth_noise_std == 0.0 and cfg.depth_dropout == 0.0:
            return depth
        shape = tuple(depth.shape[1:])
        out = depth
        if cfg.depth_noise_std > 0.0:
            far, near = self.sim.params.camera_far, self.sim.params.camera_near
            noise = self.depth_streams.normal(shape).to(depth.device, depth.dtype)
            valid = (depth > 0.0) & (depth < 1.0)
            noisy = (depth + noise * (cfg.depth_noise_std / far)).clamp(0.0, 1.0)
            noisy = torch.where(noisy * far < near, torch.zeros_like(noisy), noisy)
            out = torch.where(valid, noisy, depth)
        if cfg.depth_dropout > 0.0:
            u = self.depth_streams.uniform(shape).to(depth.device)
            out = torch.where(u < cfg.depth_dropout, torch.zeros_like(out), out)
        return out

    # ------------------------------------------------------------------ state
    def state_dict(self) -> dict:
        return {
            "streams": [
                s.state_dict() for s in (self.reset_streams, self.obs_streams, self.depth_streams)
            ],
            "draws": self._draws.clone(),
            "latency": self.latency.clone(),
            "queue": self._queue.clone(),
        }

    def load_state_dict(self, state: dict) -> None:
        streams = (self.reset_streams, self.obs_streams, self.depth_streams)
        for stream, saved in zip(streams, state["streams"], strict=True):
            stream.load_state_dict(saved)
        self._draws = state["draws"].to(self.device).clone()
        self.latency = state["latency"].to(self.device).clone()
        self._queue = state["queue"].to(self.device, self._queue.dtype).clone()


def _yawed(quat: torch.Tensor, yaw: torch.Tensor) -> torch.Tensor:
    """Unit quaternions [n, 4] (w, x, y, z) turned by yaw [n] rad about the world's z axis."""
    c, s = torch.cos(0.5 * yaw), torch.sin(0.5 * yaw)
    w, x, y, z = quat.unbind(-1)
    # (c, 0, 0, s) * (w, x, y, z)
    return torch.stack([c * w - s * z, c * x - s * y, c * y + s * x, c * z + s * w], -1)
