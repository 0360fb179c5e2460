"""Run an exported aerialpush policy (`aerialpush export`) in a plain control loop, with numpy
and onnxruntime only (docs/deploy.md).

    python docs/examples/run_exported_policy.py policy.onnx --steps 50 [--realtime]

`read_state` stands in for the vehicle's state estimate (the 16 entries of docs/deploy.md) and
`send_action` for the velocity command; replace them with the controller's own I/O. With
--realtime the loop keeps the policy's control period (`control_dt` in the file, 0.1 s).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import onnxruntime as ort


class ExportedPolicy:
    """One policy step per call, for one vehicle. A DreamerV3 file's recurrent state (previous
    action, deterministic `deter`, one-hot `stoch`) is kept here between calls; `reset()`
    starts a new episode (the next step then starts from the initial state)."""

    def __init__(self, path: str, seed: int = 0, threads: int = 1):
        options = ort.SessionOptions()
        options.intra_op_num_threads = threads
        options.inter_op_num_threads = 1
        self.session = ort.InferenceSession(path, options, providers=["CPUExecutionProvider"])
        self.meta = json.loads(self.session.get_modelmeta().custom_metadata_map["aerialpush"])
        self.recurrent = self.meta["algo"] == "dreamer"
        self.rng = np.random.default_rng(seed)  # the uniforms of the latent's sample
        self.reset()

    def reset(self) -> None:
        m = self.meta
        self.is_first = True
        if self.recurrent:  # zeros, as the agent's initial state (is_first makes them so anyway)
            self.prev_action = np.zeros((1, m["action_dim"]), np.float32)
            self.deter = np.zeros((1, m["deter"]), np.float32)
            self.stoch = np.zeros((1, m["groups"], m["classes"]), np.float32)

    def __call__(self, state: np.ndarray, depth: np.ndarray | None = None) -> np.ndarray:
        """state [16] (raw, docs/deploy.md), depth [1, S, S] in [0, 1] for a depth policy ->
        action [4] in [-1, 1]."""
        feed = {"state": np.asarray(state, np.float32).reshape(1, -1)}
        if "depth" in self.meta["inputs"]:
            feed["depth"] = np.asarray(depth, np.float32)[None]
        if not self.recurrent:
            return self.session.run(["action"], feed)[0][0]
        m = self.meta
        feed["is_first"] = np.array([self.is_first])
        feed["prev_action"] = self.prev_action
        feed["deter"], feed["stoch"] = self.deter, self.stoch
        feed["uniform"] = self.rng.random((1, m["groups"], m["classes"]), dtype=np.float32)
        action, self.deter, self.stoch = self.session.run(
            ["action", "next_deter", "next_stoch"], feed
        )
        self.prev_action, self.is_first = action, False
        return action[0]


def read_state(step: int) -> np.ndarray:
    """A stand-in state estimate: the vehicle level and at rest at the task's start, the arm
    0.345 m behind the cube's centre, the goal 0.5 m beyond the cube, straight ahead."""
    state = np.zeros(16, np.float32)
    state[8] = 0.345  # d_mo, m
    state[9:12] = (1.0, 0.0, 0.0)  # u_mo in frame M
    state[12] = 0.5  # d_og^xy, m
    state[13] = 0.0  # delta d_og^xy, m (0 on an episode's first step)
    state[14:16] = (1.0, 0.0)  # u_mg^xy in frame M
    return state


def send_action(step: int, action: np.ndarray) -> None:
    """A stand-in for the velocity command (docs/deploy.md maps the action to velocities)."""
    print(f"step {step}: action {np.array2string(action, precision=4, floatmode='fixed')}")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("policy", help="an exported .onnx file")
    parser.add_argument("--steps", type=int, default=50)
    parser.add_argument("--realtime", action="store_true", help="keep the control period")
    args = parser.parse_args(argv)
    policy = ExportedPolicy(args.policy)
    period = policy.meta["control_dt"]  # s
    depth = None
    if "depth" in policy.meta["inputs"]:
        depth = np.ones(policy.meta["input_shapes"]["depth"][1:], np.float32)  # nothing near
    for step in range(args.steps):
        start = time.perf_counter()
        action = policy(read_state(step), depth)
        send_action(step, action)
        if args.realtime:
            time.sleep(max(0.0, period - (time.perf_counter() - start)))


if __name__ == "__main__":
    main()
