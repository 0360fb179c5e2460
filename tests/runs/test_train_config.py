"""TrainConfig presets, dotted `--set` overrides and the dict round trip used by checkpoints."""

import json

import pytest
import torch

from aerialpush.config_io import apply_overrides, from_dict, to_dict
from aerialpush.runs.train_config import PRESETS, TrainConfig, preset


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_presets_round_trip_through_json(name):
    config = preset(name)
    again = from_dict(TrainConfig, json.loads(json.dumps(to_dict(config))))
    assert again == config


def test_the_depth_preset_is_the_cpu_preset_with_the_papers_inputs():
    cpu, depth = preset("cpu"), preset("cpu-depth")
    assert depth.env.depth and depth.env.depth_size == 64
    assert depth.agent == cpu.agent and depth.hours == cpu.hours
    image_bytes = 2 * depth.env.depth_size**2  # float16 in the replay
    # the replay and its saved copy within half of the 2-core machine's 24 GiB
    assert 2 * depth.replay_capacity * image_bytes < 12 * 2**30
    with pytest.raises(ValueError, match="no PPO variant"):
        preset("cpu-depth", algo="ppo")


def test_overrides_reach_nested_fields_with_their_types():
    config = apply_overrides(
        preset("debug"),
        [
            "agent.behavior.horizon=7",
            "agent.model_lr=1e-3",
            "env.depth=true",
            "eval_frictions=[0.2, 0.5]",
            "prefill_policy=scripted",
        ],
    )
    assert config.agent.behavior.horizon == 7
    assert config.agent.model_lr == 1e-3
    assert config.env.depth is True
    assert config.eval_frictions == (0.2, 0.5)
    assert config.prefill_policy == "scripted"
    assert preset("debug").agent.behavior.horizon != 7  # presets are not mutated


@pytest.mark.parametrize(
    ("assignment", "message"),
    [
        ("nonsense=1", "unknown config key 'nonsense'"),
        ("agent.behavior.nope=1", "unknown config key"),
        ("batch=two", "cannot parse 'two'"),
        ("batch=2.5", "expected an integer"),
        ("env.depth=3", "expected true or false"),
        ("agent=1", "is a group"),
        ("batch", "expects key=value"),
        ("batch=0", "batch must be >= 1"),
        ("prefill_policy=magic", "prefill policy must be one of"),
        ("env.task=circle", "unknown task 'circle'"),
        ("agent.behavior.actor_grad=magic", "actor_grad must be"),
    ],
)
def test_bad_overrides_name_the_problem(assignment, message):
    with pytest.raises(ValueError, match=message):
        apply_overrides(preset("debug"), [assignment])


def test_unknown_fields_in_a_saved_config_are_rejected():
    data = to_dict(preset("debug"))
    data["mystery"] = 1
    with pytest.raises(ValueError, match="mystery"):
        from_dict(TrainConfig, data)


def test_a_config_saved_with_a_retired_field_loads_when_it_holds_the_value_left():
    data = to_dict(preset("debug"))
    data["env"]["task_logic"] = "kernel"  # saved before the torch task logic left the package
    assert from_dict(TrainConfig, data) == preset("debug")
    data["env"]["task_logic"] = "torch"
    with pytest.raises(ValueError, match="task_logic = 'torch' is no longer supported"):
        from_dict(TrainConfig, data)


def test_compile_auto_compiles_the_long_runs_only():
    """The `cpu` and `paper` presets compile the update for runs long enough to repay it: a
    2-hour run (14,400 planned updates) compiles, the quick start's 8,000 steps (372) do not;
    an explicit true or false is kept; the decided value is what a run saves."""
    from aerialpush.runs.train_config import AUTO_COMPILE_UPDATES
    from aerialpush.training.options import TrainOptions

    cpu = preset("cpu")
    assert cpu.agent.compile == "auto" and preset("paper").agent.compile == "auto"
    assert cpu.planned_updates() == 14400.0 and cpu.resolved().agent.compile is True
    short = TrainOptions(steps=8000).config()
    assert short.planned_updates() == (8000 - 2048) / 16 < AUTO_COMPILE_UPDATES
    assert short.resolved().agent.compile is False
    assert preset("paper").resolved().agent.compile is True
    for word, value in (("true", True), ("false", False)):
        fixed = apply_overrides(short, [f"agent.compile={word}"])
        assert fixed.agent.compile is value and fixed.resolved() == fixed
    assert apply_overrides(cpu, ["agent.compile=false", "agent.compile=auto"]) == cpu
    with pytest.raises(ValueError, match="cannot parse 'maybe'"):
        apply_overrides(cpu, ["agent.compile=maybe"])
    with pytest.raises(ValueError, match="resolved by the training config"):
        from aerialpush.agent.dreamer import Dreamer

        Dreamer({"state": ((3,), torch.float32)}, 2, 1, cpu.agent)


def test_ppo_precision_auto_is_bfloat16_where_the_processor_has_it(monkeypatch):
    """PPO's `cpu` and `paper` blocks compile the update and take bfloat16 where the device
    multiplies it natively (`aerialpush.runs.hardware.native_bf16`), float32 elsewhere."""
    import aerialpush.runs.train_config as train_config
    from aerialpush.ppo.learner import PPO

    ppo = preset("cpu", algo="ppo")
    assert ppo.ppo.compile is True and ppo.ppo.precision == "auto"
    for native, expected in ((True, "bf16"), (False, "fp32")):
        monkeypatch.setattr(train_config, "native_bf16", lambda device, n=native: n)
        assert ppo.resolved().ppo.precision == expected
        assert preset("paper", algo="ppo").resolved().ppo.precision == expected
    fixed = apply_overrides(ppo, ["ppo.precision=fp32"])
    assert fixed.resolved().ppo.precision == "fp32"
    with pytest.raises(ValueError, match="resolved by the training config"):
        PPO({"state": ((3,), torch.float32)}, 2, 1, ppo.ppo)


def test_native_bf16_reads_the_processors_flags(monkeypatch, tmp_path):
    import aerialpush.runs.hardware as hardware

    for flags, expected in (("fpu avx512f avx512_bf16", True), ("fpu avx2 avx512f", False)):
        info = tmp_path / "cpuinfo"
        info.write_text("\n".join(["processor : 0", f"flags : {flags}", ""]))
        real_path = hardware.Path
        monkeypatch.setattr(
            hardware,
            "Path",
            lambda p, real=real_path, i=info: real(i) if p == "/proc/cpuinfo" else real(p),
        )
        assert hardware.native_bf16("cpu") is expected
        monkeypatch.setattr(hardware, "Path", real_path)
