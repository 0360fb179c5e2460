"""Friction (and mass) from an observed push: least squares on the cube's trajectory through the
differentiable rollout, BFGS from several starting guesses batched as envs, and a 1-sigma
uncertainty from the Gauss-Newton curvature of the loss and a likelihood-ratio profile."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import torch

from aerialpush.config import SimConfig
from aerialpush.diff.push import rollout_push
from aerialpush.identify.observation import ObservationError, PushObservation
from aerialpush.identify.profile import PushProfile
from aerialpush.sim.assets import SceneAssets, load_assets, world_params
from aerialpush.sim.body_views import STATE_WIDTH, BodyView


@dataclass(frozen=True)
class IdentifyConfig:
    """How `identify` fits; the physics is `sim`'s (float64: the gradient checks' precision; the
    process's Taichi precision is fixed by its first use)."""

    estimate_mass: bool = False  # fit the object's mass (kg) as well as the friction
    # starting friction of each batched fit (one env each): log-spaced over the pushable range
    guesses: tuple[float, ...] = (0.05, 0.07, 0.1, 0.14, 0.2, 0.28, 0.4, 0.58, 0.85)
    mass_guess: float = 0.0  # kg, the starting mass; 0: the assets' mass
    iterations: int = 12  # quasi-Newton iterations, one rollout and its backward pass each
    max_step: float = 0.5  # the largest step in log friction (and log mass) per iteration
    tolerance: float = 1e-3  # stop when the best fit's step in log friction (and log mass) is
    # below this, and its step in start yaw below yaw_tolerance
    yaw_tolerance: float = 1e-3  # rad: a start-yaw error e biased the friction by ~1.6 e^2 at
    # mu 0.3 (even in e: the push is mirror-symmetric), 2e-6 at 1e-3 rad, far below the 1 mm
    # noise's sigma (~2e-4)
    jacobian_step: float = 1e-4  # relative step of the uncertainty's first central differences
    # the uncertainty's second pass: central differences over +- this many first-pass sigmas, a
    # secant across the small jumps that contact events put into the trajectory (0: one pass)
    secant_sigmas: float = 2.0
    # after the descents, the loss at BATCH frictions over +- this fraction of the best one (the
    # other parameters fixed): contact events split the loss into basins a few 1e-3 apart (at
    # mu 0.6 the descents ended at 0.5962 with the noise-free truth's basin at 0.6000); where a
    # scanned point is lower, the descents start again from the scan's points (0: no scan)
    scan_width: float = 0.02
    # every descent's first inverse Hessian in log friction from the batch: the secant of the
    # gradient across the two starts that bracket the minimum (else a first step of max_step/10)
    bracket_start: bool = True
    # fit the cube's start yaw with the friction (from the median of the first REST_SECONDS):
    # the push is mirror-symmetric about yaw 0, so a start-yaw error biases the friction by its
    # square: the median's error alone (~0.008 rad at 1 mm noise) biased mu 0.3 by +1.2e-4
    fit_start_yaw: bool = True
    yaw_length: float = 0.05  # m per rad: the yaw error's weight (the cube's half edge)
    min_displacement: float = 0.002  # m: a cube that moves less leaves the friction unidentifiable
    sim: SimConfig = SimConfig(precision="f64", cpu_threads=1)
    profile: PushProfile = PushProfile()  # where the vehicle starts relative to the cube

    def __post_init__(self):
        if not self.guesses or any(not g > 0 for g in self.guesses):
            raise ValueError(f"guesses must be > 0, got {self.guesses}")
        if len(self.guesses) > BATCH:
            raise ValueError(f"at most {BATCH} guesses, got {len(self.guesses)}")
        if self.iterations < 1 or not self.max_step > 0 or not self.tolerance > 0:
            raise ValueError("iterations >= 1, max_step > 0 and tolerance > 0 needed")
        if not self.yaw_tolerance > 0:
            raise ValueError(f"yaw_tolerance must be > 0 rad, got {self.yaw_tolerance!r}")
        if not 0 < self.jacobian_step < 0.5:
            raise ValueError(f"jacobian_step must be in (0, 0.5), got {self.jacobian_step!r}")
        if not 0 <= self.scan_width < 0.5:
            raise ValueError(f"scan_width must be in [0, 0.5), got {self.scan_width!r}")
        if not 0 <= self.secant_sigmas <= 10:
            raise ValueError(f"secant_sigmas must be in [0, 10], got {self.secant_sigmas!r}")
        if self.mass_guess < 0 or self.yaw_length <= 0 or self.min_displacement < 0:
            raise ValueError("mass_guess >= 0, yaw_length > 0 and min_displacement >= 0 needed")


@dataclass(frozen=True)
class IdentifyResult:
    """The estimate and what it cost."""

    friction: float
    friction_sigma: float  # 1-sigma (Gauss-Newton curvature, noise from the residuals)
    mass: float  # kg (the assets' mass unless estimated)
    mass_sigma: float | None  # None unless estimate_mass
    start_yaw: float  # rad, the cube's start yaw (fitted unless fit_start_yaw is off)
    rms_error: float  # m, root mean square of the fit's position residuals
    noise_estimate: float  # m, the residuals' standard deviation per coordinate
    seconds: float  # wall time of the fit, including the uncertainty's rollouts
    rollouts: int  # forward + backward passes of the batch (a backward counted as one forward)
    env_seconds: float  # simulated seconds summed over envs, backward passes counted as forward
    guesses: tuple[tuple[float, float], ...]  # (start, end) friction of each batched fit
    fitted: torch.Tensor  # [T, 3] the cube's fitted x, y (m), yaw (rad) at the samples

    def summary(self) -> dict:
        out = {k: v for k, v in self.__dict__.items() if k not in ("fitted", "guesses")}
        out["guesses"] = [list(g) for g in self.guesses]
        return out


BATCH = 9  # envs of every rollout (padded): one compilation serves the fit, its uncertainty
# (1 + 2 x 3 rows) and the simulation
YAW_UNIT = 0.1  # rad per unit of the fit's start-yaw coordinate: the largest step moves the
# yaw by max_step x 0.1 rad


class PushModel:
    """The observation's push as a function of (friction, mass, cube start x, y) per env."""

    def __init__(self, observation: PushObservation, config: IdentifyConfig, assets: SceneAssets):
        self.observation = observation
        self.config = config
        self.assets = assets
        self.params = world_params(assets, config.sim)
        self.dt = config.sim.substep
        self.substeps = max(1, math.ceil(float(observation.time[-1]) / self.dt - 1e-9))
        # zero-order hold of the sampled commands onto the substeps
        starts = torch.arange(self.substeps, dtype=torch.float64) * self.dt
        index = torch.searchsorted(observation.time, starts + 1e-9, right=True) - 1
        self.command = observation.command[index.clamp(min=0)]  # [S, 4]
        # linear interpolation of substep states at the sample times
        position = observation.time / self.dt
        self.lower = position.floor().long().clamp(max=self.substeps - 1)
        self.weight = (position - self.lower).clamp(0.0, 1.0)
        # the cube's start yaw: the median over the samples of the first REST_SECONDS (the cube
        # at rest, before the arm reaches it), not the first sample alone, whose yaw noise would
        # turn the simulated cube against the arm and bias the friction
        at_rest = observation.time <= observation.time[0] + REST_SECONDS
        self.start_yaw = float(observation.cube[at_rest, 2].median())

    def predict(
        self, friction, mass, start_xy, start_yaw=None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """[G] friction, [G] kg, [G, 2] m, optional [G] rad (default: `self.start_yaw` for
        all) -> ([G, T, 3] the cube's x, y, yaw at the samples, [G] bool: the rollout met a
        contact it does not simulate, e.g. the cube off the table's edge). G <= BATCH; the
        rollout's batch is padded to BATCH envs with copies of the first."""
        used = friction.shape[0]
        if used > BATCH:
            raise ValueError(f"at most {BATCH} envs per rollout, got {used}")
        if start_yaw is None:
            start_yaw = torch.full_like(friction, self.start_yaw)
        pad = [0] * (BATCH - used)
        friction = torch.cat([friction, friction[pad]])
        mass = torch.cat([mass, mass[pad]])
        start_xy = torch.cat([start_xy, start_xy[pad]])
        start_yaw = torch.cat([start_yaw, start_yaw[pad]])
        g = BATCH
        cube = torch.zeros(g, STATE_WIDTH, dtype=torch.float64)
        body = BodyView.of(cube)
        body.pos[:, :2] = start_xy
        body.pos[:, 2] = self.assets.table_top_z + self.params.object_half[2]
        body.quat[:, 0] = torch.cos(start_yaw / 2)  # yaw about z
        body.quat[:, 3] = torch.sin(start_yaw / 2)
        vehicle = self.config.profile.vehicle_start(
            self.params, start_xy, self.assets.vehicle_start[2]
        )
        thrust = torch.full((g, 4), self.params.vehicle_mass * self.params.gravity / 4)
        command = self.command[:, None].expand(self.substeps, g, 4)
        rollout = rollout_push(
            vehicle, thrust.double(), cube, command, friction, mass, sim=self.config.sim,
            assets=self.assets, on_unsupported="report",
        )  # fmt: skip
        traj = BodyView.of(rollout.object)
        lo, w = self.lower, self.weight[None, :, None]
        pose = torch.cat([traj.pos[..., :2], _yaw(traj.quat)[..., None]], -1).transpose(0, 1)
        pose = (1 - w) * pose[:, lo] + w * pose[:, lo + 1]
        return pose[:used], (rollout.unsupported > 0)[:used]

    def residuals(self, predicted: torch.Tensor) -> torch.Tensor:
        """[G, T, 3] predicted from the first sample's position -> [G, T, 3] residuals in m
        (yaw scaled by yaw_length), with the best rigid translation of x, y removed.

        The push is invariant under translating the cube and the vehicle together on the table,
        so the cube's unknown start (the first sample is as noisy as the others) is fitted in
        closed form: the mean x, y residual."""
        error = self.observation.cube[None] - predicted
        shift = torch.zeros_like(error)
        shift[..., :2] = error[..., :2].mean(1, keepdim=True)
        scale = torch.tensor([1.0, 1.0, self.config.yaw_length], dtype=torch.float64)
        return (error - shift) * scale

    def fitted(self, predicted: torch.Tensor) -> torch.Tensor:
        """[T, 3] the prediction with the closed-form start translation applied."""
        error = self.observation.cube - predicted
        out = predicted.clone()
        out[:, :2] += error[:, :2].mean(0)
        return out

    def evaluate(
        self, friction, mass, start_yaw=None
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """[G] friction, [G] kg, optional [G] rad start yaw -> ([G] loss m^2, [G, T, 3]
        prediction, [G] bool unsupported).

        The loss is the mean squared residual plus UNSUPPORTED_PENALTY where the rollout met a
        contact it does not simulate (e.g. the cube off the table's edge): the line search then
        steps back."""
        g = friction.shape[0]
        start = self.observation.cube[:1, :2].expand(g, 2)
        predicted, unsupported = self.predict(friction, mass, start, start_yaw)
        loss = self.residuals(predicted).square().mean((1, 2))
        return loss + UNSUPPORTED_PENALTY * unsupported.to(loss.dtype), predicted, unsupported


UNSUPPORTED_PENALTY = 1.0  # m^2
REST_SECONDS = 0.1  # s from the first sample during which the cube is taken to be at rest


def _yaw(quat: torch.Tensor) -> torch.Tensor:
    w, x, y, z = quat.unbind(-1)
    return torch.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def identify(
    observation: PushObservation,
    config: IdentifyConfig | None = None,
    assets: SceneAssets | None = None,
) -> IdentifyResult:
    """Estimate the table's friction (and with `config.estimate_mass` the object's mass).

    Least squares on the cube's trajectory: each guess in `config.guesses` is one env of every
    rollout and runs its own quasi-Newton descent (BFGS with a backtracking line search) in log
    friction, the cube's start yaw (`config.fit_start_yaw`) and log mass (`estimate_mass`), with
    the gradient from the differentiable rollout's backward pass; the cube's start position is
    fitted in closed form (`PushModel.residuals`); the guess with the lowest loss wins, and a
    profile of the loss over the friction about it (`_uncertainty`) may move it to a lower
    point. Raises ObservationError if the cube never moves by `config.min_displacement`.
    """
    config = config or IdentifyConfig()
    assets = assets or load_assets()
    moved = observation.displacement()
    if moved < config.min_displacement:
        raise ObservationError(
            f"the cube moves {moved * 1000:.1f} mm at most (< {config.min_displacement * 1000:g}"
            " mm): the friction is unidentifiable from this trajectory"
        )
    began = time.perf_counter()
    model = PushModel(observation, config, assets)
    mass0 = config.mass_guess or model.params.object_mass
    names = ["friction"] + ["mass"] * config.estimate_mass + ["yaw"] * config.fit_start_yaw
    x = torch.zeros(len(config.guesses), len(names), dtype=torch.float64)
    x[:, 0] = torch.log(torch.tensor(config.guesses, dtype=torch.float64))
    if config.estimate_mass:
        x[:, 1] = math.log(mass0)
    if config.fit_start_yaw:
        x[:, -1] = model.start_yaw / YAW_UNIT
    rollouts = 0

    def physical(point: torch.Tensor) -> dict[str, torch.Tensor]:
        """[G, P] fit coordinates -> {friction, mass, yaw} [G] each (the unfitted ones fixed)."""
        friction = torch.exp(point[:, 0])
        fixed = torch.full_like
        return {
            "friction": friction,
            "mass": torch.exp(point[:, 1]) if config.estimate_mass else fixed(friction, mass0),
            "yaw": point[:, -1] * YAW_UNIT
            if config.fit_start_yaw
            else fixed(friction, model.start_yaw),
        }

    def evaluate(point: torch.Tensor):
        nonlocal rollouts
        point = point.clone().requires_grad_(True)
        p = physical(point)
        loss, _predicted, _unsupported = model.evaluate(p["friction"], p["mass"], p["yaw"])
        (loss.sum() * 1e6).backward()  # in mm^2: well scaled for the line search
        rollouts += 2  # a backward pass counted as one forward
        return loss.detach() * 1e6, point.grad

    tolerance = torch.full((len(names),), config.tolerance, dtype=torch.float64)
    if config.fit_start_yaw:
        tolerance[-1] = config.yaw_tolerance / YAW_UNIT
    x, f = _batched_bfgs(evaluate, x, config, tolerance)
    ends = x[:, 0].clone()  # each guess's descent's end, log friction
    best = int(torch.argmin(f))
    if config.scan_width > 0:
        scan = x[best].repeat(BATCH, 1)
        scan[:, 0] += torch.log1p(
            torch.linspace(-config.scan_width, config.scan_width, BATCH, dtype=x.dtype)
        )
        with torch.no_grad():
            p = physical(scan)
            f_scan, _predicted, unsupported = model.evaluate(p["friction"], p["mass"], p["yaw"])
        f_scan = torch.where(unsupported, torch.full_like(f_scan, math.inf), f_scan)
        rollouts += 1
        if float(f_scan.min()) * 1e6 < float(f[best]):  # a lower basin: descend from the scan
            x_scan, f_rescan = _batched_bfgs(evaluate, scan, config, tolerance)
            if float(f_rescan.min()) < float(f[best]):
                x, f = x_scan, f_rescan
                best = int(torch.argmin(f))
    estimate = {k: float(v[best]) for k, v in physical(x).items()}
    estimate, sigma, noise, fitted, passes = _uncertainty(model, estimate, names, config)
    rollouts += passes
    return IdentifyResult(
        friction=estimate["friction"],
        friction_sigma=sigma["friction"],
        mass=estimate["mass"],
        mass_sigma=sigma["mass"] if config.estimate_mass else None,
        start_yaw=estimate["yaw"],
        rms_error=float((observation.cube[:, :2] - fitted[:, :2]).square().mean().sqrt()),
        noise_estimate=noise,
        seconds=time.perf_counter() - began,
        rollouts=rollouts,
        env_seconds=rollouts * BATCH * model.substeps * model.dt,
        guesses=tuple(
            (float(g), float(torch.exp(e))) for g, e in zip(config.guesses, ends, strict=True)
        ),
        fitted=fitted,
    )


def _batched_bfgs(evaluate, x: torch.Tensor, config: IdentifyConfig, tolerance: torch.Tensor):
    """Independent BFGS descents, one per row of x [G, P], from one batched evaluation per
    iteration (`evaluate(x)` -> (loss [G], gradient [G, P])): a row whose trial point fails the
    Armijo condition keeps its point and shrinks its step. Stops when the best row's accepted
    step is below `tolerance` [P] in every coordinate. Returns (x, loss)."""
    g_count, width = x.shape
    eye = torch.eye(width, dtype=x.dtype)
    f, grad = evaluate(x)
    # a diagonal first inverse Hessian: a first step of max_step / 10 in every coordinate
    scale = config.max_step / 10 / grad.abs().clamp(min=1e-12)
    inverse = torch.diag_embed(scale)
    curvature = _bracket_curvature(x[:, 0], f, grad[:, 0]) if config.bracket_start else None
    if curvature is not None:
        inverse[:, 0, 0] = 1.0 / curvature
    alpha = torch.ones(g_count, dtype=x.dtype)
    for _ in range(config.iterations):
        direction = -(inverse @ grad[..., None])[..., 0]
        norm = direction.norm(dim=1, keepdim=True)
        direction = direction * (config.max_step / norm.clamp(min=config.max_step))
        step = alpha[:, None] * direction
        trial = x + step
        f_new, grad_new = evaluate(trial)
        slope = (grad * direction).sum(1)
        accept = torch.isfinite(f_new) & (f_new <= f + 1e-4 * alpha * slope)
        y_vec = grad_new - grad
        sy = (step * y_vec).sum(1)
        for i in torch.nonzero(accept & (sy > 1e-12)).flatten().tolist():
            left = eye - torch.outer(step[i], y_vec[i]) / sy[i]
            inverse[i] = left @ inverse[i] @ left.T + torch.outer(step[i], step[i]) / sy[i]
        x = torch.where(accept[:, None], trial, x)
        f = torch.where(accept, f_new, f)
        grad = torch.where(accept[:, None], grad_new, grad)
        alpha = torch.where(accept, torch.ones_like(alpha), alpha * 0.3)
        best = int(torch.argmin(f))
        if bool(accept[best]) and bool((step[best].abs() < tolerance).all()):
            break
    return x, f


def _bracket_curvature(coord: torch.Tensor, loss: torch.Tensor, slope: torch.Tensor):
    """The curvature of the loss in one coordinate where its minimum lies, from the starts of a
    batch: the secant of the slope across neighbouring starts (in `coord`) between which the
    slope turns from negative to positive, the bracket with the lowest loss at either end.
    Returns None when no neighbours bracket a minimum."""
    order = torch.argsort(coord)
    c, f, g = coord[order], loss[order], slope[order]
    best, curvature = math.inf, None
    for i in range(len(c) - 1):
        if g[i] < 0 <= g[i + 1] and c[i + 1] > c[i]:
            low = float(torch.minimum(f[i], f[i + 1]))
            if low < best:
                best, curvature = low, float((g[i + 1] - g[i]) / (c[i + 1] - c[i]))
    return curvature


def _uncertainty(model: PushModel, estimate: dict[str, float], names: list[str], config):
    """The 1-sigma of the fitted parameters (`names` of friction, mass, yaw), and the friction
    moved to the lowest loss near the descent's end.

    cov = s^2 (J^T J)^-1, J the (start-translation removed) residuals' Jacobian by central
    differences (one batched rollout per pass), s^2 the residuals' variance with the parameters'
    and the translation's 2 dof counted. The first pass steps each parameter by
    `config.jacobian_step` of its value (of 1 rad for the yaw). Contact events (onsets,
    stick/slip) put jumps into the loss as a function of the parameters, of the size of the
    1 mm noise's sigma and, at high friction, larger, with local minima between them; so then:

    - a profile of the loss over the friction at +- PROFILE_SIGMAS first-pass sigmas (one
      batched rollout, the other parameters fixed) moves the friction to its lowest point;
    - a second pass (`config.secant_sigmas` > 0) takes the differences over +- that many
      first-pass sigmas: the secant across the jumps;
    - the friction's sigma is at least the half-width of the profile's points within a
      likelihood ratio of 1 sigma (n (L - L_min) / s^2 <= 1): the interval spans minima that
      the data do not tell apart.

    Returns (estimate, {name: sigma}, s, fitted [T, 3] at the estimate, rollouts)."""
    order = ("friction", "mass", "yaw")
    base = torch.tensor([estimate[k] for k in order], dtype=torch.float64)
    steps = config.jacobian_step * torch.tensor(
        [estimate["friction"], estimate["mass"], 1.0], dtype=torch.float64
    )
    index = [order.index(n) for n in names]
    sigma, s2, predicted = _jacobian_pass(model, base, steps, index)
    rollouts, spread = 1, 0.0
    if config.secant_sigmas > 0:
        offsets = torch.linspace(-PROFILE_SIGMAS, PROFILE_SIGMAS, BATCH, dtype=torch.float64)
        frictions = (base[0] + float(sigma[0]) * offsets).clamp(min=0.5 * float(base[0]))
        with torch.no_grad():
            loss, _p, unsupported = model.evaluate(
                frictions, torch.full_like(frictions, base[1]), torch.full_like(frictions, base[2])
            )
        rollouts += 1
        loss = torch.where(unsupported, torch.full_like(loss, math.inf), loss)
        base[0] = frictions[int(torch.argmin(loss))]
        for k, i in enumerate(index):
            # the secant's half-width; kept inside the parameter's positive range
            width = config.secant_sigmas * float(sigma[k])
            limit = 0.5 * float(base[i]) if order[i] != "yaw" else math.inf
            steps[i] = min(max(width, float(steps[i])), limit)
        sigma, s2, predicted = _jacobian_pass(model, base, steps, index)
        rollouts += 1
        count = predicted.numel()  # the residuals the loss averages
        within = count * (loss - loss.min()) / max(s2, 1e-30) <= 1.0
        spread = float((frictions[within] - base[0]).abs().max())
    out = {n: float(sigma[k]) for k, n in enumerate(names)}
    out["friction"] = max(out["friction"], spread)
    out.setdefault("mass", 0.0)
    estimate = dict(estimate, friction=float(base[0]))
    return estimate, out, math.sqrt(s2), model.fitted(predicted), rollouts


PROFILE_SIGMAS = 4.0  # the friction profile's half-width in first-pass sigmas (9 points)


def _jacobian_pass(model: PushModel, base: torch.Tensor, steps: torch.Tensor, index: list[int]):
    """One batched rollout: base [3] (friction, mass, yaw) and +- steps [3] in the parameters
    `index` -> (sigmas [len(index)], s^2 m^2, the prediction at base [T, 3])."""
    rows = [base]
    for i in index:
        for sign in (1.0, -1.0):
            row = base.clone()
            row[i] += sign * steps[i]
            rows.append(row)
    theta = torch.stack(rows)
    with torch.no_grad():
        _loss, predicted, _unsupported = model.evaluate(theta[:, 0], theta[:, 1], theta[:, 2])
    r = model.residuals(predicted)
    columns = [
        (r[1 + 2 * k] - r[2 + 2 * k]).flatten() / (2 * steps[i]) for k, i in enumerate(index)
    ]
    jac = torch.stack(columns, 1)
    residual = r[0].flatten()
    dof = max(residual.numel() - len(index) - 2, 1)
    s2 = float(residual.square().sum()) / dof
    cov = s2 * torch.linalg.pinv(jac.T @ jac)
    return cov.diagonal().clamp(min=0).sqrt(), s2, predicted[0]


def simulate_observation(
    friction: float,
    mass: float | None = None,
    noise: float = 0.0,
    seed: int = 0,
    profile: PushProfile | None = None,
    sim: SimConfig | None = None,
    assets: SceneAssets | None = None,
) -> PushObservation:
    """The documented push (`PushProfile`) at `friction` (and mass kg), sampled every
    profile.sample_interval with Gaussian noise of `noise` m on x, y and noise / yaw_length rad
    on yaw (IdentifyConfig's yaw weight: the same noise at the cube's corner)."""
    profile = profile or PushProfile()
    sim = sim or IdentifyConfig().sim
    assets = assets or load_assets()
    times = profile.sample_times()
    clean = PushObservation(times, torch.zeros(len(times), 3, dtype=torch.float64),
                            profile.command_at(times))  # fmt: skip
    config = IdentifyConfig(sim=sim, profile=profile, guesses=(0.5,))
    model = PushModel(clean, config, assets)
    start = torch.tensor([list(assets.object_start[:2])], dtype=torch.float64)
    mass = mass or model.params.object_mass
    with torch.no_grad():
        pose, unsupported = model.predict(
            torch.tensor([friction], dtype=torch.float64),
            torch.tensor([mass], dtype=torch.float64),
            start,
        )
    if bool(unsupported[0]):
        raise ValueError(
            f"the push at friction {friction:g} leaves what the differentiable rollout simulates"
            " (e.g. the cube slides off the table)"
        )
    pose = pose[0]
    generator = torch.Generator().manual_seed(seed)
    scale = torch.tensor([noise, noise, noise / config.yaw_length], dtype=torch.float64)
    pose = pose + torch.randn(pose.shape, generator=generator, dtype=torch.float64) * scale
    return PushObservation(times, pose, clean.command)
