"""The `aerialpush` command line (Typer). Commands parse options, build a config, call aerialpush."""

from __future__ import annotations

import sys
from pathlib import Path

import typer

from aerialpush.config import (
    EVAL_ENVS,
    EVAL_FRICTIONS,
    EVAL_SECONDS,
    EVAL_SEED,
    FRICTION_MAX,
    FRICTION_MIN,
    RANDOMIZATION_PROFILES,
    TASKS,
)

TASK_HELP = f"{' | '.join(TASKS)} (repeatable; default all)"
RANDOMIZE_HELP = (
    f"domain randomisation: {' | '.join(RANDOMIZATION_PROFILES)} (docs/spec.md section 7)"
)
MU_RANGE = f"[{FRICTION_MIN:g}, {FRICTION_MAX:g}]"
RAY_HELP = "run on Ray: auto (the running cluster), local (start one here) or HOST:PORT"

app = typer.Typer(
    help="Aerial non-prehensile pushing: simulate, train, evaluate, render.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
)


def _fail(message: str) -> None:
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(2)


@app.callback()
def _root() -> None:
    """aerialpush: a caged quadrotor with an arm pushes a cube to goals on a table."""


def _policy_source(policy: str | None, checkpoint: Path | None, seed: int, sample: bool = False):
    """A built-in policy or a checkpoint (not both); ValueError naming a bad one."""
    from aerialpush.evaluation.policies import policy_source

    if policy is not None and checkpoint is not None:
        raise ValueError("give either --policy or --checkpoint, not both")
    return policy_source(policy, checkpoint, seed, sample=sample)


@app.command()
def train(
    preset: str = typer.Option("cpu", help="debug | cpu | cpu-depth | paper"),
    algo: str = typer.Option(None, help="dreamer (DreamerV3, the default) | ppo (state only)"),
    task: str = typer.Option(None, help="alternating | random (default: the preset's)"),
    envs: int = typer.Option(None, help="parallel envs (default: the preset's)"),
    steps: int = typer.Option(None, help="env steps to train for, summed over envs"),
    hours: float = typer.Option(None, help="wall-clock budget in hours (0: none)"),
    logdir: Path = typer.Option(Path("runs/push"), help="run directory"),
    seed: int = typer.Option(None, help="training seed (default 0)"),
    device: str = typer.Option(None, help="cpu | cuda (the agent's and the physics' device)"),
    depth: bool = typer.Option(None, "--depth/--no-depth", help="depth images as agent input"),
    prefill: str = typer.Option(
        None, help="POLICY:STEPS seeds the replay before training (scripted:64000, random:2048)"
    ),
    set_: list[str] = typer.Option(None, "--set", help="override any config field: key=value"),
    resume: bool = typer.Option(False, help="continue the run in --logdir from its checkpoint"),
    seeds: str = typer.Option(None, help="comma list: one run per seed in <logdir>/seed<k>"),
    ray: str = typer.Option(None, "--ray", help=RAY_HELP + " (one task per --seeds run)"),
    cpus_per_run: int = typer.Option(1, help="with --ray: CPUs (torch and Taichi threads) per run"),
    gpus_per_run: float = typer.Option(None, help="with --ray: GPUs per run (default 1 on cuda)"),
    randomize: str = typer.Option(None, help=RANDOMIZE_HELP + "; default: none, or the run's"),
) -> None:
    """Train DreamerV3 (or PPO) on the push task; metrics, checkpoints and config land in --logdir.

    With --seeds, one run per seed in <logdir>/seed<k> (in turn here, or as Ray tasks with --ray)."""
    from aerialpush.runs.checkpoint import LATEST, CheckpointError
    from aerialpush.training.options import TrainOptions, plan_runs

    options = TrainOptions(
        preset=preset,
        algo=algo,
        task=task,
        num_envs=envs,
        steps=steps,
        hours=hours,
        seed=seed,
        device=device,
        depth=depth,
        prefill=prefill,
        randomize=randomize,
        overrides=tuple(set_ or ()),
    )
    try:
        if ray is not None and seeds is None:
            raise ValueError("--ray trains one run per seed: give --seeds (e.g. --seeds 0,1)")
        runs = plan_runs(options, logdir, resume, seeds)
        if ray is not None:
            from aerialpush.cluster.connection import check_address, require_ray

            require_ray()
            check_address(ray)
            if cpus_per_run < 1:
                raise ValueError(f"--cpus-per-run must be >= 1, got {cpus_per_run}")
    except (ValueError, CheckpointError) as e:
        _fail(str(e))
    if seeds is None:
        from aerialpush.training.train import train as run_training

        summary = run_training(
            runs[0].config,
            logdir,
            resume=resume,
            show_progress=sys.stderr.isatty(),
            echo=typer.echo,
        )
        c = summary["counters"]
        typer.echo(
            f"{'interrupted' if summary['interrupted'] else 'done'}: {c['env_steps']} env steps, "
            f"{c['updates']} updates, {c['seconds'] / 60:.1f} min; checkpoint {logdir / LATEST}"
        )
        for key, value in summary["eval"].items():
            if key.count("/") == 2:
                typer.echo(f"  {key}: {value:.2f}")
        return
    from aerialpush.cluster.connection import RayUnavailable, connected
    from aerialpush.cluster.train import train_on_ray
    from aerialpush.training.seed_runs import train_in_turn

    try:
        if ray is None:
            summaries = train_in_turn(runs, resume, sys.stderr.isatty(), typer.echo)
        else:
            with connected(ray):
                results = train_on_ray(runs, resume, cpus_per_run, gpus_per_run, typer.echo)
            summaries = [r["summary"] for r in results]
    except RayUnavailable as e:
        _fail(str(e))
    for run, summary in zip(runs, summaries, strict=True):
        c = summary["counters"]
        typer.echo(
            f"seed {run.seed}: {c['env_steps']} env steps, {c['updates']} updates; "
            f"checkpoint {run.logdir / LATEST}"
        )


CHECKPOINT_HELP = "a trained agent: checkpoint file or run directory (from `aerialpush train`)"
SELECT_HELP = (
    "which checkpoint of a run directory: latest; first-goal (the paper's selection: the "
    "earliest snapshot completing a goal on a screen of 10 envs per mu, seed 2027); or best (the "
    "snapshot completing the most goals on that screen)"
)


@app.command("eval")
def eval_command(
    policy: str = typer.Option(None, help="built-in policy: scripted (default) | random | zero"),
    checkpoint: Path = typer.Option(None, help=CHECKPOINT_HELP),
    task: list[str] = typer.Option(None, help=TASK_HELP),
    friction: str = typer.Option(
        ",".join(f"{mu:g}" for mu in EVAL_FRICTIONS), help="comma-separated object-table mu"
    ),
    envs: int = typer.Option(EVAL_ENVS, help="envs per friction value"),
    seconds: float = typer.Option(EVAL_SECONDS, help="episode length (s)"),
    seed: int = typer.Option(EVAL_SEED, help="evaluation seed (distinct from training seeds)"),
    out: Path = typer.Option(None, help="write the results as JSON to this file"),
    select: str = typer.Option("latest", help=SELECT_HELP),
    sample: bool = typer.Option(
        False,
        "--sample",
        help="a checkpoint's agent samples its actions (each env's own stream) instead of acting "
        "greedily (the protocol)",
    ),
    randomize: str = typer.Option("none", help=RANDOMIZE_HELP),
) -> None:
    """Goals completed per episode, per task and friction (docs/spec.md section 9); prints a table, writes JSON."""
    from rich.console import Console
    from rich.table import Table

    from aerialpush.atomic_io import check_writable
    from aerialpush.config import randomization_profile
    from aerialpush.evaluation.evaluate import (
        EvalConfig,
        evaluate,
        parse_frictions,
        results_table_rows,
    )
    from aerialpush.evaluation.selection import resolve_checkpoint

    try:
        if checkpoint is not None:
            checkpoint = resolve_checkpoint(checkpoint, select, typer.echo)
        elif select != "latest":
            raise ValueError("--select needs --checkpoint")
        source = _policy_source(policy, checkpoint, seed, sample)
        config = EvalConfig(
            policy=source.label,
            tasks=tuple(task) if task else TASKS,
            frictions=parse_frictions(friction),
            envs=envs,
            seconds=seconds,
            seed=seed,
            randomization=randomization_profile(randomize),
        )
        if out is not None:
            check_writable(out)
    except ValueError as e:
        _fail(str(e))
    result = evaluate(
        config, source.make, show_progress=sys.stderr.isatty(), depth_size=source.depth_size
    )
    table = Table(
        title=f"goals per {seconds:g} s episode, policy {source.label}, {envs} envs per friction"
    )
    for col in ("task", "friction", "mean", "std"):
        table.add_column(col, justify="right")
    for row in results_table_rows(result["results"]):
        table.add_row(*row)
    Console().print(table)
    if out is not None:
        from aerialpush.atomic_io import write_json_atomic

        write_json_atomic(out, result)
        typer.echo(f"results: {out}")


@app.command("export")
def export_command(
    checkpoint: Path = typer.Option(..., help=CHECKPOINT_HELP),
    out: Path = typer.Option(..., help="the file to write (e.g. policy.onnx)"),
    format_: str = typer.Option(
        "onnx", "--format", help="onnx (needs the export extra: onnx, onnxruntime) | torchscript"
    ),
    select: str = typer.Option("latest", help=SELECT_HELP),
) -> None:
    """Write a trained agent's greedy acting step as an ONNX or TorchScript file for a controller:
    the raw observation in, the action out (DreamerV3: its recurrent state in and out too).
    Inputs, outputs and an example loop: docs/deploy.md."""
    from aerialpush.evaluation.selection import resolve_checkpoint
    from aerialpush.export.writer import check_format, export_policy, require_onnx

    try:
        check_format(format_)
        if format_ == "onnx":
            require_onnx()  # before any screening of --select first-goal
        checkpoint = resolve_checkpoint(checkpoint, select, typer.echo)
        result = export_policy(checkpoint, out, format_)
    except ValueError as e:
        _fail(str(e))
    typer.echo(
        f"{result.algo} policy of {checkpoint} ({result.env_steps} env steps) -> {result.path} "
        f"({result.format}; matches the agent to {result.max_error:.1e})"
    )
    for kind, shapes in (("in", result.input_shapes), ("out", result.output_shapes)):
        for name, shape in shapes.items():
            typer.echo(f"  {kind:<3} {name:<12} [{', '.join(str(d) for d in shape)}]")


@app.command()
def sweep(
    friction: str = typer.Option("0.2:0.6:0.1", help="lo:hi:step (inclusive) or a comma list"),
    policy: list[str] = typer.Option(None, help="built-in policy (repeatable; default scripted)"),
    checkpoint: list[Path] = typer.Option(None, help=CHECKPOINT_HELP + " (repeatable)"),
    task: list[str] = typer.Option(None, help=TASK_HELP),
    envs: int = typer.Option(EVAL_ENVS, help="envs per friction value"),
    seconds: float = typer.Option(EVAL_SECONDS, help="episode length (s)"),
    seed: int = typer.Option(EVAL_SEED, help="evaluation seed"),
    out: Path = typer.Option(Path("sweep"), help="output directory (created if missing)"),
    select: str = typer.Option("latest", help=SELECT_HELP),
    ray: str = typer.Option(None, "--ray", help=RAY_HELP + " (cells as Ray tasks)"),
    chunk_envs: int = typer.Option(
        0, help="with --ray: at most this many envs per task (0: a cell)"
    ),
    cpus_per_task: int = typer.Option(
        1, help="with --ray: CPUs (torch and Taichi threads) per task"
    ),
    randomize: str = typer.Option("none", help=RANDOMIZE_HELP),
) -> None:
    """The paper's figure: goals per episode vs friction for each policy; CSV, JSON and PNG."""
    import dataclasses

    from aerialpush.config import randomization_profile
    from aerialpush.evaluation.evaluate import EvalConfig, evaluate
    from aerialpush.evaluation.policies import policy_source
    from aerialpush.evaluation.selection import resolve_checkpoint
    from aerialpush.evaluation.sweep import parse_friction_spec, write_sweep

    try:
        chosen = [resolve_checkpoint(path, select, typer.echo) for path in checkpoint or []]
        if ray is not None:
            from aerialpush.cluster.connection import check_address, require_ray

            require_ray()
            check_address(ray)
            if cpus_per_task < 1:
                raise ValueError(f"--cpus-per-task must be >= 1, got {cpus_per_task}")
        sources = [policy_source(None, path, seed) for path in chosen]
        names = list(policy) if policy else ([] if sources else ["scripted"])
        sources += [policy_source(name, None, seed) for name in names]
        frictions = parse_friction_spec(friction)
        randomization = randomization_profile(randomize)
        configs = {
            source.label: EvalConfig(
                policy=source.label,
                tasks=tuple(task) if task else TASKS,
                frictions=frictions,
                envs=envs,
                seconds=seconds,
                seed=seed,
                randomization=randomization,
            )
            for source in sources
        }
        if out.exists() and not out.is_dir():
            raise ValueError(f"--out {out} exists and is not a directory")
        if not out.parent.is_dir():
            raise ValueError(f"directory {out.parent} does not exist")
        if ray is not None:
            from aerialpush.cluster.sweep import env_chunks

            env_chunks(envs, chunk_envs)  # validates
    except ValueError as e:
        _fail(str(e))
    if ray is not None:
        from aerialpush.cluster.connection import RayUnavailable, connected
        from aerialpush.cluster.sweep import sweep_on_ray

        policies = [(str(p), p) for p in chosen] + [(name, None) for name in names]
        try:
            with connected(ray):
                cells, _ = sweep_on_ray(
                    policies, configs[sources[-1].label], chunk_envs, cpus_per_task, typer.echo
                )
        except RayUnavailable as e:
            _fail(str(e))
        config_dict = dataclasses.asdict(configs[sources[-1].label])
    else:
        cells = []
        for source in sources:
            result = evaluate(
                configs[source.label],
                source.make,
                show_progress=sys.stderr.isatty(),
                depth_size=source.depth_size,
            )
            cells += [{"policy": source.label, **row} for row in result["results"]]
        config_dict = result["config"]
    out.mkdir(exist_ok=True)
    common = {k: v for k, v in config_dict.items() if k != "policy"}
    paths = write_sweep(out, cells, {**common, "policies": [s.label for s in sources]})
    for row in cells:
        typer.echo(
            f"{row['policy']:>9} {row['task']:>11} mu={row['friction']:.2f} goals {row['completions_mean']:.2f} +- {row['completions_std']:.2f}"
        )
    typer.echo("wrote " + ", ".join(str(p) for p in paths.values()))


@app.command()
def render(
    policy: str = typer.Option(None, help="built-in policy: scripted (default) | random | zero"),
    checkpoint: Path = typer.Option(None, help=CHECKPOINT_HELP),
    task: str = typer.Option(TASKS[0], help=" | ".join(TASKS)),
    friction: float = typer.Option(0.4, help=f"object-table mu, in {MU_RANGE}"),
    seconds: float = typer.Option(30.0, help="episode length (s)"),
    seed: int = typer.Option(EVAL_SEED, help="seed (random goals, random policy)"),
    out: Path = typer.Option(Path("episode.mp4"), help="output MP4 file"),
    width: int = typer.Option(640, help="frame width (px), at least 640"),
    height: int = typer.Option(360, help="frame height (px), at least 360"),
    camera: str = typer.Option(
        "follow", help="follow (keeps the vehicle and the cube in view) | fixed (above the table)"
    ),
    randomize: str = typer.Option("none", help=RANDOMIZE_HELP),
) -> None:
    """One episode as a video: third-person view, trails, goal, depth inset, heads-up line."""
    from aerialpush.atomic_io import check_writable
    from aerialpush.config import EnvConfig, randomization_profile

    try:
        source = _policy_source(policy, checkpoint, seed)
        randomization = randomization_profile(randomize)
        # the env's own checks: task, friction, episode length
        EnvConfig(num_envs=1, task=task, friction=friction, episode_seconds=seconds)
        if width < 640 or height < 360:
            raise ValueError(f"frames must be at least 640x360, got {width}x{height}")
        if out.suffix.lower() != ".mp4":
            raise ValueError(f"--out must be an .mp4 file, got {out}")
        check_writable(out)
    except ValueError as e:
        _fail(str(e))
    from aerialpush.evaluation.video import ViewConfig, render_episode

    try:
        view = ViewConfig(width=width, height=height, camera=camera)
    except ValueError as e:
        _fail(str(e))
    info = render_episode(
        out,
        source.make,
        task,
        friction,
        seconds,
        seed,
        view,
        show_progress=sys.stderr.isatty(),
        depth_size=source.depth_size or EnvConfig().depth_size,  # the inset is always drawn
        randomization=randomization,
    )
    typer.echo(
        f"wrote {out}: {info['frames']} frames, {info['goals']} goals, return {info['return']:.0f}"
    )


@app.command()
def curves(
    logdir: list[Path] = typer.Argument(..., help="run directories (each with metrics.jsonl)"),
    out: Path = typer.Option(Path("learning_curve.png"), help="output PNG"),
) -> None:
    """Learning curves of training runs: return and goals per episode vs env steps and hours."""
    from aerialpush.atomic_io import check_writable
    from aerialpush.evaluation.learning_curve import plot_runs

    try:
        for d in logdir:
            if not (d / "metrics.jsonl").is_file():
                raise ValueError(f"{d} holds no metrics.jsonl (not a training run directory)")
        check_writable(out)
    except ValueError as e:
        _fail(str(e))
    plot_runs(list(logdir), out)
    typer.echo(f"wrote {out}")


@app.command()
def figure(
    results: list[str] = typer.Argument(
        ..., help="eval or sweep JSON files (from --out), each as PATH or PATH=LABEL"
    ),
    out: Path = typer.Option(Path("sweep.png"), help="output PNG"),
) -> None:
    """The paper's figure (goals per episode vs friction, mean +- 1 std, one panel per task) from
    saved evaluations and sweeps, one series per evaluated policy."""
    from aerialpush.atomic_io import check_writable
    from aerialpush.evaluation.sweep import result_cells, write_figure

    cells, lengths = [], set()
    try:
        for item in results:
            path, _, label = item.partition("=")
            rows, seconds = result_cells(Path(path), label or None)
            cells += rows
            lengths.add(seconds)
        if len(lengths) > 1:
            raise ValueError(f"the files' episodes differ in length ({sorted(lengths)} s)")
        check_writable(out)
    except ValueError as e:
        _fail(str(e))
    write_figure(out, cells, lengths.pop())
    typer.echo(f"wrote {out}: {len(cells)} cells")


@app.command()
def table(
    results: list[str] = typer.Argument(
        ..., help="eval JSON files (from --out), each as PATH=ROW|COLUMN, e.g. a policy and an env"
    ),
    out: Path = typer.Option(Path("table"), help="output stem: writes .md, .csv and .png"),
) -> None:
    """Goals per episode (mean over each file's frictions) of saved evaluations as one table:
    a row per policy, a column per evaluation (e.g. the robustness table); Markdown, CSV, PNG."""
    from aerialpush.atomic_io import check_writable
    from aerialpush.evaluation.goal_table import load_cell, markdown, parse_entry, write_table

    try:
        cells = [load_cell(*parse_entry(item)) for item in results]
        for ext in ("md", "csv", "png"):
            check_writable(out.with_suffix(f".{ext}"))
    except ValueError as e:
        _fail(str(e))
    paths = write_table(out, cells)
    typer.echo(markdown(cells), nl=False)
    typer.echo("wrote " + ", ".join(str(p) for p in paths.values()))


@app.command()
def identify(
    observation: Path | None = typer.Argument(
        None, help="observed push, CSV or NPZ (columns: see `aerialpush.identify.COLUMNS`)"
    ),
    simulate: float | None = typer.Option(
        None, help="instead of a file: simulate the documented push at this friction"
    ),
    simulate_mass: float | None = typer.Option(None, help="kg, the simulated object's mass"),
    noise: float = typer.Option(0.0, help="m, Gaussian noise on the simulated positions"),
    seed: int = typer.Option(0, help="the simulated noise's seed (trial k uses seed + k)"),
    trials: int = typer.Option(1, help="simulated trials (--simulate): the 1-sigma coverage"),
    mass: bool = typer.Option(False, "--mass", help="estimate the object's mass too"),
    out: Path | None = typer.Option(None, help="JSON with the estimate (key 'friction')"),
    plot: Path | None = typer.Option(None, help="PNG of observed vs fitted trajectory"),
    save_observation: Path | None = typer.Option(
        None, help="write the (first) simulated observation as CSV or NPZ"
    ),
) -> None:
    """Estimate the table's friction (and the object's mass) from a push, by gradient descent
    through the differentiable simulator."""
    import math

    from aerialpush.atomic_io import check_writable, write_json_atomic
    from aerialpush.identify import fit as id_fit
    from aerialpush.identify.observation import load_observation
    from aerialpush.identify.observation import save_observation as write_observation
    from aerialpush.identify.plot import plot_fit
    from aerialpush.identify.trials import Trial, simulated_trials, trial_statistics

    try:
        if (observation is None) == (simulate is None):
            raise ValueError("give an observation file or --simulate MU (one of them)")
        if simulate is not None and not 0 < simulate <= 1.5:
            raise ValueError(f"--simulate must be in (0, 1.5], got {simulate}")
        if not (math.isfinite(noise) and noise >= 0):
            raise ValueError(f"--noise must be >= 0 m, got {noise}")
        if simulate_mass is not None and not simulate_mass > 0:
            raise ValueError(f"--simulate-mass must be > 0 kg, got {simulate_mass}")
        if trials < 1 or (trials > 1 and simulate is None):
            raise ValueError("--trials must be >= 1, and above 1 only with --simulate")
        for path in (out, plot, save_observation):
            if path is not None:
                check_writable(path)
        config = id_fit.IdentifyConfig(estimate_mass=mass)

        def report(trial: Trial) -> None:
            r = trial.result
            line = f"friction {r.friction:.4f} +- {r.friction_sigma:.4f}"
            if mass:
                line += f", mass {r.mass:.4f} +- {r.mass_sigma:.4f} kg"
            typer.echo(
                f"{line}; rms error {1000 * r.rms_error:.2f} mm; {r.seconds:.1f} s, "
                f"{r.rollouts} rollouts of {id_fit.BATCH} envs"
            )

        if simulate is not None:
            trials_run = simulated_trials(
                simulate, trials, noise, seed, simulate_mass, config, on_trial=report
            )
        else:
            seen = load_observation(observation)
            trials_run = [Trial(seen, id_fit.identify(seen, config))]
            report(trials_run[0])
        if save_observation is not None:
            write_observation(trials_run[0].observation, save_observation)
    except ValueError as e:  # ObservationError included: a bad file, or an unidentifiable push
        _fail(str(e))
    first, results = trials_run[0].observation, [trial.result for trial in trials_run]
    payload = {"friction": results[0].friction, "result": results[0].summary()}
    if simulate is not None:
        payload["true_friction"] = simulate
        payload["noise"] = noise
        if trials > 1:
            stats = trial_statistics(results, simulate)
            payload["trials"] = stats
            typer.echo(
                f"{trials} trials: 1-sigma coverage {100 * stats['coverage_1sigma']:.0f} %, "
                f"max |error| {stats['max_abs_error']:.4f}"
            )
    if out is not None:
        write_json_atomic(out, payload)
        typer.echo(f"wrote {out}")
    if plot is not None:
        plot_fit(first, results[0], plot, truth=simulate)
        typer.echo(f"wrote {plot}")


def main() -> None:
    app()


if __name__ == "__main__":
    main()
