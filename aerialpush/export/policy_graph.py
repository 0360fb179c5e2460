"""The acting step of a trained agent as one torch module with explicit inputs and outputs, ready
to be traced into an ONNX or TorchScript file (docs/deploy.md).

Each graph runs the agent's own acting code, not a copy of it, so the observation scaling and the
greedy action are exactly the checkpoint's:

- PPO (`PPOStep`): `PPO.act(obs, explore=False)`: the running observation normaliser, the
  policy's mean, clipped to [-1, 1] as the env clips it. Inputs `state` [N, 16] float32 (the raw
  observation vector); output `action` [N, 4].
- DreamerV3 (`DreamerStep`): one `RecurrentActor.act(obs, explore=False)`: the encoder (the
  running vector scale where the run has one, symlog, the MLP; the CNN for a depth image), the
  RSSM's posterior step, the mode of the actor's distribution. The recurrent state the actor keeps
  per env becomes explicit: inputs `state` [N, 16] (and `depth` [N, 1, S, S] for a depth run),
  `is_first` [N] bool, `prev_action` [N, 4], `deter` [N, D], `stoch` [N, G, K] (one-hot), and
  `uniform` [N, G, K] in [0, 1), the uniforms of the posterior's Gumbel-max sample (the agent
  draws them from per-env streams); outputs `action` [N, 4], `next_deter` [N, D], `next_stoch`
  [N, G, K]. The initial state is zeros with `is_first` true, as the agent's
  (`RSSM.initial`, and `obs_step` zeroes the state and the previous action where `is_first`).

N, the batch, is free in the files.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field

import torch
from torch import nn

from aerialpush.agent.dreamer import Dreamer
from aerialpush.ppo.learner import INPUT_KEY, PPO

GRAPH_VERSION = 1  # the layout of inputs, outputs and metadata below
FLAG_KEY = "is_first"


@dataclass(frozen=True)
class PolicyGraph:
    """A traceable acting step: `module(*inputs)` (inputs in the order of `input_names`, e.g.
    from `sample_inputs`) returns the outputs, in the order of
    `output_names`; `input_shapes`/`output_shapes` give each tensor's shape with "N" for the
    batch; `metadata` (plain JSON values) travels inside the exported file."""

    algo: str
    module: nn.Module
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    input_shapes: dict[str, list]
    output_shapes: dict[str, list]
    metadata: dict = field(default_factory=dict)

    def file_metadata(self) -> dict:
        """`metadata` with the inputs' and outputs' names and shapes (what a file carries)."""
        return {
            **self.metadata,
            "inputs": list(self.input_names),
            "outputs": list(self.output_names),
            "input_shapes": self.input_shapes,
            "output_shapes": self.output_shapes,
        }

    def run(self, inputs: tuple[torch.Tensor, ...]) -> tuple[torch.Tensor, ...]:
        """The outputs of the eager module on `inputs`, always a tuple."""
        with torch.no_grad(), tracing_context():
            out = self.module(*inputs)
        return out if isinstance(out, tuple) else (out,)


@contextlib.contextmanager
def tracing_context():
    """No argument validation inside torch.distributions (it would put data-dependent Python
    branches into a trace); restored afterwards."""
    previous = torch.distributions.Distribution._validate_args
    torch.distributions.Distribution.set_default_validate_args(False)
    try:
        yield
    finally:
        torch.distributions.Distribution.set_default_validate_args(previous)


class PPOStep(nn.Module):
    """state [N, D] float32 (raw) -> action [N, A] in [-1, 1]: the learner's greedy `act`, in
    float32."""

    def __init__(self, learner: PPO):
        super().__init__()
        self.model = learner.model  # registered: its parameters become the graph's weights
        self.learner = learner

    def forward(self, state: torch.Tensor) -> torch.Tensor:
        with float32_acting(self.learner):
            return self.learner.act({INPUT_KEY: state}, explore=False)


class GivenUniforms:
    """The noise protocol of `RecurrentActor` and `RSSM._sample` (`uniform(shape)` ->
    [N, *shape]) answered by a tensor given as a graph input."""

    def __init__(self, uniform: torch.Tensor):
        self.value = uniform

    def uniform(self, shape) -> torch.Tensor:
        if tuple(self.value.shape[1:]) != tuple(shape):
            raise ValueError(f"uniforms of shape {tuple(self.value.shape[1:])}, expected {shape}")
        return self.value


class DreamerStep(nn.Module):
    """(observation entries..., is_first, prev_action, deter, stoch, uniform) -> (action,
    next_deter, next_stoch): one greedy step of the agent's `RecurrentActor`, its state given and
    returned instead of kept. Computes in float32 (a bf16 run's acting autocast is left out)."""

    def __init__(self, agent: Dreamer):
        super().__init__()
        self.world_model = agent.world_model  # registered: the graph's weights
        self.behavior = agent.behavior
        self.agent = agent
        self.obs_keys = tuple(agent.world_model.input_keys)

    def forward(self, *inputs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        k = len(self.obs_keys)
        obs = dict(zip(self.obs_keys, inputs[:k], strict=True))
        is_first, prev_action, deter, stoch, uniform = inputs[k:]
        obs[FLAG_KEY] = is_first
        actor = self.agent.recurrent_actor(1, noise=GivenUniforms(uniform))
        # the actor's per-env state, given; `logits` is carried by the RSSM but never read
        actor.state = {"deter": deter, "stoch": stoch, "logits": torch.zeros_like(stoch)}
        actor.prev_action = prev_action
        with float32_acting(self.agent):
            action = actor.act(obs, explore=False)
        return action, actor.state["deter"], actor.state["stoch"]


@contextlib.contextmanager
def float32_acting(agent):
    """The agent (a Dreamer or a PPO learner) acts without its mixed-precision context (its
    `autocast()`, bf16 runs) for the duration: an exported graph is float32 throughout. The
    agent is restored afterwards."""
    had_own = "autocast" in vars(agent)
    previous = vars(agent).get("autocast")
    agent.autocast = contextlib.nullcontext
    try:
        yield
    finally:
        if had_own:
            agent.autocast = previous
        else:
            del agent.autocast


def ppo_graph(learner: PPO, metadata: dict) -> PolicyGraph:
    """The graph of a PPO learner's greedy step."""
    d, a = learner.obs_dim, learner.action_dim
    return PolicyGraph(
        algo="ppo",
        module=PPOStep(learner).eval(),
        input_names=(INPUT_KEY,),
        output_names=("action",),
        input_shapes={INPUT_KEY: ["N", d]},
        output_shapes={"action": ["N", a]},
        metadata={"algo": "ppo", "state_dim": d, "action_dim": a, **metadata},
    )


def dreamer_graph(agent: Dreamer, obs_space: dict, metadata: dict) -> PolicyGraph:
    """The graph of a Dreamer agent's greedy acting step, the recurrent state explicit."""
    rssm = agent.world_model.rssm.config
    a = agent.action_dim
    obs_keys = tuple(agent.world_model.input_keys)
    latent = {"deter": ["N", rssm.deter], "stoch": ["N", rssm.groups, rssm.classes]}
    input_shapes = {
        **{key: ["N", *obs_space[key][0]] for key in obs_keys},
        FLAG_KEY: ["N"],
        "prev_action": ["N", a],
        **latent,
        "uniform": ["N", rssm.groups, rssm.classes],
    }
    return PolicyGraph(
        algo="dreamer",
        module=DreamerStep(agent).eval(),
        input_names=tuple(input_shapes),
        output_names=("action", "next_deter", "next_stoch"),
        input_shapes=input_shapes,
        output_shapes={
            "action": ["N", a],
            "next_deter": latent["deter"],
            "next_stoch": latent["stoch"],
        },
        metadata={
            "algo": "dreamer",
            "state_dim": obs_space[INPUT_KEY][0][0] if INPUT_KEY in obs_space else 0,
            "action_dim": a,
            "deter": rssm.deter,
            "groups": rssm.groups,
            "classes": rssm.classes,
            "obs_keys": list(obs_keys),
            **metadata,
        },
    )


def sample_inputs(graph: PolicyGraph, batch: int, seed: int = 0) -> tuple[torch.Tensor, ...]:
    """Plausible inputs of `graph` with `batch` rows (traces and checks, not real observations):
    the state standard normal, images and uniforms in [0, 1), actions and `deter` in [-1, 1],
    `stoch` one-hot, `is_first` true on every other row."""
    gen = torch.Generator().manual_seed(seed)
    out = []
    for name in graph.input_names:
        shape = (batch, *graph.input_shapes[name][1:])
        if name == FLAG_KEY:
            out.append(torch.arange(batch) % 2 == 0)
        elif name == "stoch":
            index = torch.randint(shape[-1], shape[:-1], generator=gen)
            out.append(torch.nn.functional.one_hot(index, shape[-1]).float())
        elif name in ("prev_action", "deter"):
            out.append(torch.rand(shape, generator=gen) * 2 - 1)
        elif name == "uniform" or len(shape) == 4:  # uniforms, depth images
            out.append(torch.rand(shape, generator=gen))
        else:
            out.append(torch.randn(shape, generator=gen))
    return tuple(out)


def policy_graph(agent, obs_space: dict, metadata: dict | None = None) -> PolicyGraph:
    """The greedy acting step of a loaded agent (a `PPO` learner or a `Dreamer`); `obs_space`
    as saved with its checkpoint; `metadata` added to the graph's."""
    common = {"graph_version": GRAPH_VERSION, **(metadata or {})}
    if isinstance(agent, PPO):
        return ppo_graph(agent, common)
    if isinstance(agent, Dreamer):
        return dreamer_graph(agent, obs_space, common)
    raise ValueError(f"cannot export an agent of type {type(agent).__name__}")
