"""Latency of one exported policy step on the CPU: the file of `aerialpush export` run by
onnxruntime on one thread (and the TorchScript file on one torch thread), batch 1, the
DreamerV3 state carried from step to step as a controller carries it.

Latency does not depend on training, so the agents are fresh ones of the presets' sizes: PPO
(the `cpu` preset's PPO block: an MLP of 2 x 256), DreamerV3 of the `cpu` preset (deter 256,
32 x 4 latents, MLPs of 2 x 128) and of `cpu-depth` (the same with the 64 x 64 depth CNN).
Writes bench/results/export_latency_<date>.json.

    python bench/export_latency.py [--steps 2000] [--cases ppo-cpu dreamer-cpu]
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import time
from pathlib import Path

import numpy as np
import onnx
import torch

from aerialpush.agent.dreamer import Dreamer
from aerialpush.export.onnx_file import onnx_bytes, onnx_session
from aerialpush.export.policy_graph import policy_graph, sample_inputs
from aerialpush.export.torchscript_file import load_torchscript, torchscript_bytes
from aerialpush.ppo.learner import PPO
from aerialpush.runs.train_config import preset
from aerialpush.task.logic import STATE_DIM

RESULTS = Path(__file__).resolve().parent / "results"
ACTION_DIM = 4
CASES = {  # name: (algorithm, preset)
    "ppo-cpu": ("ppo", "cpu"),
    "dreamer-cpu": ("dreamer", "cpu"),
    "dreamer-cpu-depth": ("dreamer", "cpu-depth"),
}
# the state carried by the caller: output name -> the input it feeds at the next step
CARRY = {"action": "prev_action", "next_deter": "deter", "next_stoch": "stoch"}


def fresh_graph(algo: str, preset_name: str):
    """The acting graph of an untrained agent of the preset's sizes."""
    config = preset(preset_name, algo)
    obs_space = {
        "state": ((STATE_DIM,), torch.float32),
        **{flag: ((), torch.bool) for flag in ("is_first", "is_last", "is_terminal")},
        "reward": ((), torch.float32),
    }
    if config.env.depth:
        size = config.env.depth_size
        obs_space["depth"] = ((1, size, size), torch.float32)
    if algo == "ppo":
        agent = PPO(obs_space, ACTION_DIM, 1, config.resolved().ppo)
    else:
        agent = Dreamer(obs_space, ACTION_DIM, 1, config.resolved().agent)
    return policy_graph(agent, obs_space, {"control_dt": config.env.control_dt})


def percentiles(times_s: list[float]) -> dict:
    us = np.asarray(times_s) * 1e6
    return {
        "median_us": float(np.median(us)),
        "p99_us": float(np.percentile(us, 99)),
        "mean_us": float(us.mean()),
        "max_us": float(us.max()),
    }


def time_steps(step, feed: dict, steps: int, carry: bool, uniforms: np.ndarray | None) -> list:
    """Seconds per call of step(feed) -> {name: output}, the recurrent outputs fed back."""
    times = []
    for k in range(steps + 50):  # 50 warm-up steps
        if uniforms is not None:
            feed["uniform"] = uniforms[k % len(uniforms)]
        start = time.perf_counter()
        out = step(feed)
        elapsed = time.perf_counter() - start
        if k >= 50:
            times.append(elapsed)
        if carry:
            for name, value in out.items():
                feed[CARRY[name]] = value
            feed["is_first"] = np.zeros_like(feed["is_first"])
    return times


def measure(name: str, steps: int) -> dict:
    algo, preset_name = CASES[name]
    graph = fresh_graph(algo, preset_name)
    inputs = sample_inputs(graph, 1)
    feed = {n: v.numpy() for n, v in zip(graph.input_names, inputs, strict=True)}
    recurrent = algo == "dreamer"
    rng = np.random.default_rng(0)
    uniforms = (
        rng.random((256, *feed["uniform"].shape), dtype=np.float32) if recurrent else None
    )  # drawn beforehand: the step's time only
    data = onnx_bytes(graph, sample_inputs(graph, 2))
    session = onnx_session(data, threads=1)
    # the weights the step uses (the critic, decoders and heads are not in the graph)
    parameters = sum(int(np.prod(t.dims)) for t in onnx.load_from_string(data).graph.initializer)

    def onnx_step(feed):
        return dict(zip(graph.output_names, session.run(None, feed), strict=True))

    onnx_times = time_steps(onnx_step, dict(feed), steps, recurrent, uniforms)
    module, _ = load_torchscript(torchscript_bytes(graph, sample_inputs(graph, 2)))
    torch.set_num_threads(1)

    def script_step(feed):
        with torch.no_grad():
            out = module(*(torch.from_numpy(np.asarray(feed[n])) for n in graph.input_names))
        out = out if isinstance(out, tuple) else (out,)
        return {n: v.numpy() for n, v in zip(graph.output_names, out, strict=True)}

    script_times = time_steps(script_step, dict(feed), steps, recurrent, uniforms)
    return {
        "case": name,
        "algo": algo,
        "preset": preset_name,
        "parameters": parameters,
        "onnx_bytes": len(data),
        "inputs": graph.input_shapes,
        "steps": steps,
        "onnxruntime_1thread": percentiles(onnx_times),
        "torchscript_1thread": percentiles(script_times),
    }


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000, help="timed steps per case")
    parser.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    args = parser.parse_args()
    torch.set_num_threads(1)
    import onnxruntime

    rows = [measure(name, args.steps) for name in args.cases]
    result = {
        "machine": f"{cpu_model()}, {os.cpu_count()} CPUs ({platform.machine()})",
        "load_average_at_end": os.getloadavg()[0],
        "versions": {"torch": torch.__version__, "onnxruntime": onnxruntime.__version__},
        "batch": 1,
        "rows": rows,
    }
    RESULTS.mkdir(exist_ok=True)
    out = RESULTS / f"export_latency_{datetime.date.today().isoformat()}.json"
    out.write_text(json.dumps(result, indent=2) + "\n")
    for row in rows:
        o, s = row["onnxruntime_1thread"], row["torchscript_1thread"]
        print(
            f"{row['case']:<18} {row['parameters']:>9} params  onnxruntime median "
            f"{o['median_us']:7.1f} us p99 {o['p99_us']:7.1f} us   torchscript median "
            f"{s['median_us']:7.1f} us p99 {s['p99_us']:7.1f} us"
        )
    print(f"results: {out}")


if __name__ == "__main__":
    main()
