"""Fitting the model's loss coefficients to trials: the model driven by each trial's joint angle, fitted to
what the head's wheels measured.

Each trial is the model run from the trial's start of motion (its speed then, u0) with the trial's phi:
the joint encoder's samples smoothed (SmoothedPhi), or the commanded sine. What is compared comes from
the head's rolled distance s(t) (the mean of the front wheels: no heading or odometry integration),
over the whole tail periods of the steady window:

- the mean speed (s(t0 + nT) - s(t0)) / nT;
- the speed's oscillation at twice the tail frequency (each stroke pushes once), its cos and sin parts
  on the trial's clock.

Each error (model - measured) is taken over the RMS of the trials' mean speeds: errors in m/s, not
relative to each trial's speed, since what limits the model, the joint angle's reconstruction, errs
by a few 1e-5 m/s at any speed (a relative error would weight the slowest trials most). The fit
minimises them, with every coefficient >= 0, by scipy's trust-region least squares, twice: on the
mean speeds alone, then on both kinds, each weighted by 1 / its RMS error at the first solution, so
the oscillation counts as much as the model reproduces it. The standard errors come from the weighted
Jacobian and the residuals' scatter.

Identifiability (docs/study.md, identifiability() here): with phi imposed the head's motion sees the
head's and the tail's viscous losses nearly as one. On the mean speed c2 acts like 1.01 to 1.07 c1,
growing with amplitude and not with frequency, so their correlation is about -0.9999: c1 and c2 are
only as good as the mean speeds are reproduced, to 1e-4 for 1 %. The oscillation separates them better
only where it is reproduced ten times better than the mean speed (the virtual rig reproduces it to
about 1 %: there it adds nothing).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np
from scipy.optimize import least_squares

from hil_sim.errors import InputError
from hil_sim.model.integrate import half_step_times, rk4_imposed
from hil_sim.model.simulate import step_plan
from hil_sim.params import Params

LOSS_NAMES = ("mu_k", "c1", "c2", "Cd1", "Cd2")
DEFAULT_FIT = ("c1", "c2")
OSCILLATION_HARMONIC = 2  # the head's speed oscillates mostly at twice the tail frequency
BASIS_HARMONICS = 3  # harmonics in the distance fit (orthogonal over whole periods; 1 and 3 soak up asymmetry)
MODEL_RATE_HZ = 200.0  # the model's step divides 1 / this


@dataclasses.dataclass(frozen=True)
class HeadSpeed:
    """The head's forward speed over whole tail periods: its mean and its oscillation at OSCILLATION_HARMONIC
    times the tail frequency, u(t) = mean + osc_cos cos(k w t) + osc_sin sin(k w t) + ... (m/s, t on the trial's clock)."""

    mean_m_s: float
    osc_cos_m_s: float
    osc_sin_m_s: float
    n_periods: int

    @property
    def osc_amplitude_m_s(self) -> float:
        """The oscillation's amplitude."""
        return math.hypot(self.osc_cos_m_s, self.osc_sin_m_s)


def head_speed(t_s, s_m, freq_hz: float, window_s: tuple[float, float]) -> HeadSpeed:
    """HeadSpeed from the head's rolled distance s(t) (m) over the whole tail periods from the window's start.

    s is fitted by least squares with a + v t + sum_k (C_k cos k w t + S_k sin k w t), k = 1..BASIS_HARMONICS;
    the speed is its derivative: mean v, and at the harmonic k the parts k w S_k (cos) and -k w C_k (sin).
    Raises InputError when the window holds no whole period or too few samples.
    """
    t, s = np.asarray(t_s, float), np.asarray(s_m, float)
    period = 1.0 / freq_hz
    t0, t1 = float(window_s[0]), float(window_s[1])
    n = int(math.floor((t1 - t0) / period + 1e-9))
    if n < 1:
        raise InputError(f"window {t0:g} to {t1:g} s is shorter than one tail period ({period:g} s)")
    sel = (t >= t0 - 1e-9) & (t <= t0 + n * period + 1e-9)
    if sel.sum() < 4 * BASIS_HARMONICS + 4:
        raise InputError(f"window {t0:g} to {t1:g} s holds too few samples ({int(sel.sum())})")
    ts = t[sel]
    w = 2 * math.pi * freq_hz
    columns = [np.ones_like(ts), ts - t0]
    for k in range(1, BASIS_HARMONICS + 1):
        columns += [np.cos(k * w * ts), np.sin(k * w * ts)]
    design = np.column_stack(columns)
    coef = np.linalg.solve(design.T @ design, design.T @ s[sel])  # 8 x 8 normal equations: lstsq is 30x slower
    k = OSCILLATION_HARMONIC
    c_k, s_k = coef[2 * k], coef[2 * k + 1]
    return HeadSpeed(float(coef[1]), float(k * w * s_k), float(-k * w * c_k), n)


@dataclasses.dataclass(frozen=True)
class FitTrial:
    """One trial as the fit uses it: the model's input (phi, an object with evaluate(t) -> phi, phid, phidd
    and period_s: SmoothedPhi or SinePhi), the head's speed at the start of motion, the window, and what
    the trial measured."""

    trial_id: str
    freq_hz: float
    amp_deg: float
    phi: object
    u0_m_s: float
    window_s: tuple[float, float]
    measured: HeadSpeed

    @property
    def duration_s(self) -> float:
        """The model runs to the end of the window's whole periods (nothing later is compared)."""
        return self.window_s[0] + self.measured.n_periods / self.freq_hz


class _Inputs:
    """Each trial's phi tables at RK4's half steps, made once per step size (it changes only with mu_k)."""

    def __init__(self):
        self._tables: dict[tuple[int, float, int], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    def get(self, index: int, trial: FitTrial, h: float, n_steps: int):
        key = (index, h, n_steps)
        if key not in self._tables:
            self._tables[key] = tuple(np.ascontiguousarray(a) for a in trial.phi.evaluate(half_step_times(h, n_steps)))
        return self._tables[key]


def model_head_speed(params: Params, trial: FitTrial, inputs: _Inputs | None = None, index: int = 0) -> HeadSpeed:
    """The model's HeadSpeed for one trial: RK4 (the numba path of simulate) from u0 with the trial's phi."""
    duration = trial.duration_s + 1.0 / MODEL_RATE_HZ
    h, substeps, samples = step_plan(params, 1.0 / trial.freq_hz, duration, MODEL_RATE_HZ)
    n_steps = samples * substeps
    phi, phid, phidd = (inputs or _Inputs()).get(index, trial, h, n_steps)
    out = np.empty((n_steps + 1, 5))
    rk4_imposed(0.0, 0.0, 0.0, float(trial.u0_m_s), phi, phid, phidd, h, n_steps, params.model_vector(), out)
    u = out[:, 3]
    s = np.concatenate([[0.0], np.cumsum(0.5 * h * (u[1:] + u[:-1]))])
    return head_speed(np.arange(n_steps + 1) * h, s, trial.freq_hz, trial.window_s)


def model_head_speeds(params: Params, trials: Sequence[FitTrial], inputs: _Inputs | None = None) -> list[HeadSpeed]:
    """model_head_speed for every trial."""
    inputs = inputs or _Inputs()
    return [model_head_speed(params, t, inputs, i) for i, t in enumerate(trials)]


@dataclasses.dataclass(frozen=True)
class FitResult:
    """The fitted coefficients, their standard errors and correlations, how well they are determined, and
    every trial's model run.

    correlation: of the fitted coefficients (names order), from the weighted Jacobian of both kinds;
    correlation_mean_only: the same from the mean speeds' rows alone;
    condition_number: of the weighted Jacobian with each coefficient in units of its own value, over the
    coefficients not held at their bound (1: independent; large: only a combination is determined).
    """

    names: tuple[str, ...]
    values: dict[str, float]
    std_errors: dict[str, float]
    correlation: np.ndarray
    correlation_mean_only: np.ndarray
    condition_number: float
    rms_speed_error: float  # RMS (model - measured) mean speed at the fit, over the RMS mean speed
    rms_oscillation_error: float  # the same for the oscillation's parts
    trials: list[FitTrial]
    model: list[HeadSpeed]
    params: Params

    def as_dict(self) -> dict:
        """JSON fields."""

        def matrix(m):
            return [[None if not math.isfinite(v) else float(v) for v in row] for row in m]

        rows = []
        for trial, model in zip(self.trials, self.model):
            m = trial.measured
            rows.append(
                {
                    "trial_id": trial.trial_id,
                    "freq_hz": trial.freq_hz,
                    "amp_deg": trial.amp_deg,
                    "u0_m_s": trial.u0_m_s,
                    "speed_measured_m_s": m.mean_m_s,
                    "speed_model_m_s": model.mean_m_s,
                    "relative_error": model.mean_m_s / m.mean_m_s - 1,
                    "oscillation_measured_m_s": [m.osc_cos_m_s, m.osc_sin_m_s],
                    "oscillation_model_m_s": [model.osc_cos_m_s, model.osc_sin_m_s],
                }
            )
        return {
            "fitted": dict(self.values),
            "std_errors": {n: (None if not math.isfinite(v) else v) for n, v in self.std_errors.items()},
            "names": list(self.names),
            "correlation": matrix(self.correlation),
            "correlation_mean_only": matrix(self.correlation_mean_only),
            "condition_number": self.condition_number,
            "rms_speed_error": self.rms_speed_error,
            "rms_oscillation_error": self.rms_oscillation_error,
            "trials": rows,
        }


def _check_names(names: tuple[str, ...], n_trials: int) -> None:
    bad = [n for n in names if n not in LOSS_NAMES]
    if bad or len(set(names)) != len(names) or not names:
        raise InputError(f"fit: choose distinct loss coefficients among {', '.join(LOSS_NAMES)} (got {', '.join(names)})")
    if n_trials < len(names):
        raise InputError(f"fit: {n_trials} trials cannot fit {len(names)} coefficients")


def _covariance(jac: np.ndarray, free: np.ndarray, sigma2: float) -> tuple[np.ndarray, np.ndarray]:
    """Standard errors and correlations of the free columns (nan for the others and when singular)."""
    n = jac.shape[1]
    std, corr = np.full(n, np.nan), np.full((n, n), np.nan)
    if not free.any():
        return std, corr
    try:
        sub = np.linalg.inv(jac[:, free].T @ jac[:, free]) * sigma2
    except np.linalg.LinAlgError:
        std[free] = np.inf
        return std, corr
    sub_std = np.sqrt(np.clip(np.diag(sub), 0.0, None))
    std[free] = sub_std
    if np.all(sub_std > 0):
        corr[np.ix_(free, free)] = sub / np.outer(sub_std, sub_std)
    return std, corr


def _condition(jac: np.ndarray, values: np.ndarray) -> float:
    """Condition number of the Jacobian with each column in units of its coefficient's value."""
    scaled = jac * np.where(values > 0, values, 1.0)
    singular = np.linalg.svd(scaled, compute_uv=False)
    return float(singular[0] / singular[-1]) if singular[-1] > 0 else math.inf


def _scales(params: Params, names: tuple[str, ...]) -> np.ndarray:
    """Each coefficient's own size (a zero one gets a nominal size): the units the solver steps in."""
    start = np.array([getattr(params, n) for n in names], float)
    nominal = [0.01 if n == "mu_k" else 0.1 if n.startswith("c") else 0.001 for n in names]
    return np.where(start > 0, start, nominal)


def fit_losses(params: Params, trials: Sequence[FitTrial], names: Sequence[str] = DEFAULT_FIT) -> FitResult:
    """Fit the named loss coefficients (starting from params') to the trials (the module docstring).

    Raises InputError for an unknown or repeated name, fewer trials than coefficients, or a trial without a
    positive measured mean speed.
    """
    names = tuple(names)
    trials = list(trials)
    _check_names(names, len(trials))
    mean = np.array([t.measured.mean_m_s for t in trials])
    if not np.all(np.isfinite(mean) & (mean > 0)):
        raise InputError("fit: every trial needs a positive measured mean speed")
    osc = np.array([[t.measured.osc_cos_m_s, t.measured.osc_sin_m_s] for t in trials]).ravel()
    scale = _scales(params, names)
    speed_scale = float(np.sqrt(np.mean(mean**2)))
    inputs = _Inputs()
    n_trials = len(trials)

    def with_values(x) -> Params:
        return params.replace(**{n: float(v) for n, v in zip(names, x * scale)})

    def errors(x) -> tuple[np.ndarray, np.ndarray]:
        model = model_head_speeds(with_values(x), trials, inputs)
        r_mean = (np.array([m.mean_m_s for m in model]) - mean) / speed_scale
        r_osc = (np.array([[m.osc_cos_m_s, m.osc_sin_m_s] for m in model]).ravel() - osc) / speed_scale
        return r_mean, r_osc

    start = np.array([getattr(params, n) for n in names], float) / scale
    first = least_squares(lambda x: errors(x)[0], start, bounds=(0.0, np.inf), x_scale=1.0, diff_step=1e-3)
    r_mean, r_osc = errors(first.x)
    # Each kind weighted by its scatter at the first solution (never below 1e-7: model-made data fit exactly).
    sigma_mean = max(1e-7, float(np.sqrt(np.mean(r_mean**2))))
    sigma_osc = max(1e-7, float(np.sqrt(np.mean(r_osc**2))))

    def weighted(x) -> np.ndarray:
        a, b = errors(x)
        return np.concatenate([a / sigma_mean, b / sigma_osc])

    solution = least_squares(weighted, first.x, bounds=(0.0, np.inf), x_scale=1.0, diff_step=1e-3)
    fitted = with_values(solution.x)
    jac = solution.jac / scale  # d weighted residual / d coefficient
    sigma2 = float(np.sum(solution.fun**2)) / max(1, solution.fun.size - len(names))
    # A coefficient held at its bound of 0 (the data would have it negative) has no standard error (nan).
    free = solution.active_mask == 0
    std, corr = _covariance(jac, free, sigma2)
    _, corr_mean = _covariance(jac[:n_trials], free, sigma2)
    r_mean, r_osc = errors(solution.x)
    return FitResult(
        names,
        {n: getattr(fitted, n) for n in names},
        dict(zip(names, map(float, std))),
        corr,
        corr_mean,
        _condition(jac[:, free], (solution.x * scale)[free]) if free.any() else math.nan,
        float(np.sqrt(np.mean(r_mean**2))),
        float(np.sqrt(np.mean(r_osc**2))),
        trials,
        model_head_speeds(fitted, trials, inputs),
        fitted,
    )


@dataclasses.dataclass(frozen=True)
class Identifiability:
    """How well a set of trials determines the named coefficients, with and without the speed's oscillation.

    condition numbers of the Jacobians (each coefficient in units of its value, each residual over its sigma),
    correlation matrices, and relative standard errors (std / value) at the given sigmas.
    """

    names: tuple[str, ...]
    condition_mean: float
    condition_with_oscillation: float
    correlation_mean: np.ndarray
    correlation_with_oscillation: np.ndarray
    relative_std_mean: np.ndarray
    relative_std_with_oscillation: np.ndarray


def identifiability(
    params: Params,
    trials: Sequence[FitTrial],
    names: Sequence[str] = DEFAULT_FIT,
    sigma_mean: float = 1e-4,
    sigma_oscillation: float = 1e-4,
    rel_step: float = 1e-3,
) -> Identifiability:
    """The model's sensitivities at params, by forward differences of rel_step of each coefficient's size.

    sigma_mean, sigma_oscillation: the errors of the mean speed and of each oscillation part, over the
    RMS mean speed of the trials (the model's own at params).
    """
    names = tuple(names)
    trials = list(trials)
    _check_names(names, len(trials))
    inputs = _Inputs()
    sizes = _scales(params, names)

    def features(p: Params) -> tuple[np.ndarray, np.ndarray]:
        model = model_head_speeds(p, trials, inputs)
        return (np.array([m.mean_m_s for m in model]), np.array([[m.osc_cos_m_s, m.osc_sin_m_s] for m in model]).ravel())

    mean0, osc0 = features(params)
    speed_scale = float(np.sqrt(np.mean(mean0**2)))
    jm, jo = [], []
    for name, size in zip(names, sizes):
        step = rel_step * size
        mean1, osc1 = features(params.replace(**{name: getattr(params, name) + step}))
        # per relative change of the coefficient, in units of each residual's sigma
        jm.append((mean1 - mean0) / step * size / (speed_scale * sigma_mean))
        jo.append((osc1 - osc0) / step * size / (speed_scale * sigma_oscillation))
    jm, jo = np.array(jm).T, np.array(jo).T
    both = np.vstack([jm, jo])

    def stats(j: np.ndarray):
        singular = np.linalg.svd(j, compute_uv=False)
        cov = np.linalg.pinv(j.T @ j)
        std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
        return float(singular[0] / singular[-1]) if singular[-1] > 0 else math.inf, cov / np.outer(std, std), std

    c_m, r_m, s_m = stats(jm)
    c_b, r_b, s_b = stats(both)
    return Identifiability(names, c_m, c_b, r_m, r_b, s_m, s_b)
