"""`aerialpush identify` measured: accuracy against noise, the 1-sigma coverage, the cold and warm
start, and the gradient fit against a 0.02-spaced grid and a golden-section search.

Every method minimises the same loss (`PushModel.evaluate`: the cube's trajectory error with the
start translation fitted in closed form) on the same simulated pushes (`simulate_observation`,
the documented `PushProfile`), float64, one Taichi and one torch thread. Costs are counted in
rollouts of the batch (a backward pass counted as one forward), in simulated env-seconds and in
wall time. The grid and the golden section search the friction alone, the start yaw fixed at
the median of the first samples; the gradient fit fits the start yaw too. Writes
bench/results/NAME.json and NAME.md (NAME: --name, default identify).

    python bench/identify.py [--frictions 0.05 0.2 ...] [--noise-mm 0 1 5] [--trials 20] [--name N]
                             [--skip-cold] [--first-fits]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch

from aerialpush.identify.fit import BATCH, IdentifyConfig, PushModel, identify, simulate_observation
from aerialpush.identify.observation import load_observation, save_observation
from aerialpush.identify.trials import simulated_trials, trial_statistics
from aerialpush.sim.assets import load_assets

RESULTS = Path(__file__).resolve().parent / "results"
GRID_SPACING = 0.02
SEARCH_RANGE = (0.05, 0.9)  # the push stays on the table top (at mu 0.04 the cube slides off)


def _cli_seconds(cache: Path) -> float:
    """Wall time of one `aerialpush identify --simulate 0.3 --noise 0.001` process."""
    env = dict(os.environ, TI_OFFLINE_CACHE_FILE_PATH=str(cache), OMP_NUM_THREADS="1")
    command = [sys.executable, "-m", "aerialpush.cli", "identify", "--simulate", "0.3"]
    began = time.perf_counter()
    subprocess.run([*command, "--noise", "0.001"], check=True, env=env, capture_output=True)
    return time.perf_counter() - began


def _fit_file(path: Path) -> None:
    """The fit of one observation file in this (fresh) process: prints its JSON summary."""
    torch.set_num_threads(1)
    r = identify(load_observation(path))
    print(json.dumps({"friction": r.friction, "sigma": r.friction_sigma, "seconds": r.seconds}))


def first_fits(frictions: list[float], noise: float) -> list[dict]:
    """The first fit of a fresh process per friction, from an observation file (so that every
    kernel is loaded inside the fit: the case of `aerialpush identify --observed FILE`), with
    with a warm kernel cache: one untimed fit process first writes every kernel of the fit to
    the cache (Taichi writes it when a process ends, so this process's kernels may not be there
    yet)."""
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        for k, mu in enumerate([frictions[0], *frictions]):
            path = Path(folder) / f"push_{mu:g}.npz"
            save_observation(simulate_observation(mu, noise=noise, seed=1), path)
            env = dict(os.environ, OMP_NUM_THREADS="1")
            run = subprocess.run(
                [sys.executable, __file__, "--fit-file", str(path)],
                check=True, env=env, capture_output=True, text=True,
            )  # fmt: skip
            if k == 0:
                continue  # the warm-up
            row = json.loads(run.stdout.strip().splitlines()[-1])
            rows.append({"friction_true": mu, **row})
            print(f"first fit of a process, mu {mu:g}: {row['seconds']:.1f} s", flush=True)
    return rows


def grid_search(model: PushModel, mass: float) -> dict:
    """The 0.02-spaced grid over SEARCH_RANGE, BATCH frictions per rollout (forward only)."""
    began = time.perf_counter()
    lo, hi = SEARCH_RANGE
    grid = torch.arange(lo, hi + 1e-9, GRID_SPACING, dtype=torch.float64)
    losses = []
    with torch.no_grad():
        for chunk in grid.split(BATCH):
            loss, _p, _u = model.evaluate(chunk, torch.full_like(chunk, mass))
            losses.append(loss)
    loss = torch.cat(losses)
    rollouts = math.ceil(len(grid) / BATCH)
    return {
        "friction": float(grid[int(torch.argmin(loss))]),
        "rollouts": rollouts,
        "env_seconds": len(grid) * model.substeps * model.dt,
        "seconds": time.perf_counter() - began,
    }


def golden_section(model: PushModel, mass: float, tolerance: float = 1e-4) -> dict:
    """Golden-section search on SEARCH_RANGE to a bracket of `tolerance` (one friction per
    rollout: the search is sequential)."""
    began = time.perf_counter()
    ratio = (math.sqrt(5) - 1) / 2
    a, b = SEARCH_RANGE
    count = 0

    def f(mu: float) -> float:
        nonlocal count
        count += 1
        with torch.no_grad():
            x = torch.tensor([mu], dtype=torch.float64)
            return float(model.evaluate(x, torch.full_like(x, mass))[0][0])

    c, d = b - ratio * (b - a), a + ratio * (b - a)
    fc, fd = f(c), f(d)
    while b - a > tolerance:
        if fc < fd:
            b, d, fd = d, c, fc
            c = b - ratio * (b - a)
            fc = f(c)
        else:
            a, c, fc = c, d, fd
            d = a + ratio * (b - a)
            fd = f(d)
    return {
        "friction": (a + b) / 2,
        "rollouts": count,
        "env_seconds": count * model.substeps * model.dt,
        "seconds": time.perf_counter() - began,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument(
        "--frictions", type=float, nargs="+", default=[0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.8]
    )
    parser.add_argument("--noise-mm", type=float, nargs="+", default=[0.0, 1.0, 5.0])
    parser.add_argument("--trials", type=int, default=20, help="coverage trials (0: none)")
    parser.add_argument("--name", default="identify", help="stem of the result files")
    parser.add_argument("--skip-cold", action="store_true", help="skip the cold-start process")
    parser.add_argument("--first-fits", action="store_true", help="also time each friction's fit "
                        "in a fresh process, from a file (1 mm noise)")  # fmt: skip
    parser.add_argument("--fit-file", type=Path, help=argparse.SUPPRESS)  # internal: one fit
    args = parser.parse_args()
    if args.fit_file:
        _fit_file(args.fit_file)
        return
    torch.set_num_threads(1)
    out: dict = {
        "machine": f"{platform.machine()}, {os.cpu_count()} CPUs",
        "config": {"guesses": IdentifyConfig().guesses, "batch": BATCH},
    }
    if not args.skip_cold:
        with tempfile.TemporaryDirectory() as cache:
            cold = _cli_seconds(Path(cache))
            warm = _cli_seconds(Path(cache))
        out["cli_seconds"] = {"cold_cache": cold, "warm_cache": warm}
        print(f"cli: cold {cold:.1f} s, warm {warm:.1f} s", flush=True)
    assets = load_assets()
    config = IdentifyConfig()
    simulate_observation(0.3)  # compile outside the timings
    rows = []
    for noise_mm in args.noise_mm:
        for mu in args.frictions:
            seen = simulate_observation(mu, noise=noise_mm / 1000, seed=1)
            r = identify(seen, config, assets)
            model = PushModel(seen, config, assets)
            grid = grid_search(model, r.mass)
            section = golden_section(model, r.mass)
            row = {
                "noise_mm": noise_mm,
                "friction": mu,
                "gradient": {
                    "friction": r.friction,
                    "sigma": r.friction_sigma,
                    "rollouts": r.rollouts,
                    "env_seconds": r.env_seconds,
                    "seconds": r.seconds,
                },
                "grid": grid,
                "golden_section": section,
            }
            rows.append(row)
            print(
                f"noise {noise_mm:g} mm, mu {mu:g}: gradient {r.friction:.4f} +- "
                f"{r.friction_sigma:.4f} ({r.seconds:.1f} s), grid {grid['friction']:.2f} "
                f"({grid['seconds']:.1f} s), golden {section['friction']:.4f} "
                f"({section['seconds']:.1f} s)",
                flush=True,
            )
    out["accuracy"] = rows
    if args.first_fits:
        out["first_fits_1mm"] = first_fits(args.frictions, 0.001)
    coverage = {}
    for noise_mm in (1.0, 5.0) if args.trials > 0 else ():
        trials = simulated_trials(0.3, args.trials, noise_mm / 1000, 100, None, config, assets)
        stats = trial_statistics([trial.result for trial in trials], 0.3)
        coverage[str(noise_mm)] = {"trials": stats["count"]} | {
            key: stats[key]
            for key in ("coverage_1sigma", "rms_error", "mean_error", "mean_sigma", "mean_seconds")
        }
        hits = round(stats["coverage_1sigma"] * stats["count"])
        print(f"coverage at {noise_mm:g} mm: {hits}/{args.trials}", flush=True)
    out["coverage_mu_0.3"] = coverage
    out["load_average_at_end"] = os.getloadavg()
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / f"{args.name}.json").write_text(json.dumps(out, indent=1))
    (RESULTS / f"{args.name}.md").write_text(_markdown(out))
    print(f"wrote {RESULTS / args.name}.json and .md")


def _markdown(out: dict) -> str:
    load = ", ".join(f"{x:.1f}" for x in out.get("load_average_at_end", []))
    lines = [
        f"# identify, measured on {out['machine']}",
        "",
        f"Load average at the end: {load} (wall times are those of this load).",
        "",
        "| noise (mm) | true mu | gradient fit (+- 1 sigma) | rollouts | s | grid 0.02 | rollouts"
        " | s | golden section | rollouts | s |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row in out["accuracy"]:
        g, grid, gs = row["gradient"], row["grid"], row["golden_section"]
        lines.append(
            f"| {row['noise_mm']:g} | {row['friction']:g} | {g['friction']:.4f} +- "
            f"{g['sigma']:.4f} | {g['rollouts']} | {g['seconds']:.1f} | {grid['friction']:.2f} | "
            f"{grid['rollouts']} | {grid['seconds']:.1f} | {gs['friction']:.4f} | "
            f"{gs['rollouts']} | {gs['seconds']:.1f} |"
        )
    lines += [
        "",
        "Rollouts: of the batch of 9 envs for the gradient fit and the grid (9 frictions",
        "per rollout), of one env for the golden section; a backward pass counts as one.",
        "",
    ]
    for noise, c in out["coverage_mu_0.3"].items():
        lines.append(
            f"- mu 0.3, {noise} mm noise, {c['trials']} trials: the 1-sigma interval covers the "
            f"truth in {100 * c['coverage_1sigma']:.0f} % (rms error {c['rms_error']:.5f}, mean "
            f"error {c['mean_error']:+.5f}, mean sigma {c['mean_sigma']:.5f}, mean "
            f"{c['mean_seconds']:.1f} s per fit)"
        )
    if "first_fits_1mm" in out:
        fits = ", ".join(
            f"{r['seconds']:.1f} s (mu {r['friction_true']:g})" for r in out["first_fits_1mm"]
        )
        lines.append(
            "- the first fit of a fresh process, the observation read from a file (1 mm noise, "
            f"warm kernel cache: every kernel loaded inside the fit): {fits}"
        )
    if "cli_seconds" in out:
        s = out["cli_seconds"]
        lines.append(
            f"- `aerialpush identify --simulate 0.3 --noise 0.001`, whole process: "
            f"{s['cold_cache']:.0f} s with an empty kernel cache, {s['warm_cache']:.1f} s warm"
        )
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
