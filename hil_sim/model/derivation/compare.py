"""The proof that the four derivations agree: solve each at many random states and parameter sets in 40-digit arithmetic."""

from __future__ import annotations

import dataclasses
import functools
import math

import mpmath
import numpy as np
import sympy as sp

from hil_sim.model.derivation import lagrange_multipliers, nonholonomic_lagrange, sympy_mechanics, virtual_power
from hil_sim.model.derivation.kinematics import STATE_SYMBOLS, DerivedSystem, P, phidd, tau
from hil_sim.params import MODEL_PARAM_ORDER, load_params

METHODS = {
    "lagrange_multipliers": lagrange_multipliers.derive,
    "nonholonomic_lagrange": nonholonomic_lagrange.derive,
    "virtual_power": virtual_power.derive,
    "sympy_kane": sympy_mechanics.derive,
}
REFERENCE_METHOD = "virtual_power"
# Outputs of each form: form (a) gives udot and the joint torque, form (b) udot and phidd.
FORM_OUTPUTS = {"imposed": ("udot", "tau"), "torque": ("udot", "phidd")}
_INPUTS = {"imposed": phidd, "torque": tau}
_PARAM_SYMBOLS = tuple(P[name] for name in MODEL_PARAM_ORDER)


@functools.cache
def derive_all() -> dict[str, DerivedSystem]:
    """Every method's equations, derived once per process."""
    return {name: derive() for name, derive in METHODS.items()}


class NumericSolver:
    """One method's equations as 40-digit numeric functions of (state, input, parameters)."""

    def __init__(self, system: DerivedSystem, form: str):
        unknowns = system.unknowns_imposed if form == "imposed" else system.unknowns_torque
        matrix, rhs = sp.linear_eq_to_matrix([sp.expand(eq) for eq in system.equations], unknowns)
        if matrix.shape[0] != matrix.shape[1]:
            raise ValueError(f"{system.name}: {matrix.shape[0]} equations for {matrix.shape[1]} unknowns")
        args = (*STATE_SYMBOLS, _INPUTS[form], *_PARAM_SYMBOLS)
        self._matrix = sp.lambdify(args, matrix, modules="mpmath")
        self._rhs = sp.lambdify(args, rhs, modules="mpmath")
        wanted = {"udot": system.udot, "tau": tau, "phidd": phidd}
        self._outputs = [sp.lambdify((*args, *unknowns), wanted[name], modules="mpmath") for name in FORM_OUTPUTS[form]]

    def __call__(self, args: tuple) -> tuple:
        """The form's two outputs at one point (state, input, parameters), as mpf numbers."""
        solution = mpmath.lu_solve(mpmath.matrix(self._matrix(*args)), mpmath.matrix(self._rhs(*args)))
        return tuple(out(*args, *solution) for out in self._outputs)


def random_points(n_points: int, seed: int) -> list[tuple]:
    """Random (theta, u, phi, phid, input, params...) tuples around the reference rig, losses all on."""
    rng = np.random.default_rng(seed)
    base = load_params().model_vector()
    points = []
    for _ in range(n_points):
        params = base * np.exp(rng.uniform(-1.0, 1.0, base.size))
        for name, low, high in (
            ("Cd1", 0.0, 0.05),
            ("Cd2", 0.0, 0.05),
            ("mu_k", 0.0, 0.1),
            ("eps_v", 0.01, 0.5),
            ("c1", 0.0, 2.0),
            ("c2", 0.0, 2.0),
            ("k1", 0.0, 2.0),
        ):
            params[MODEL_PARAM_ORDER.index(name)] = rng.uniform(low, high)
        state = (rng.uniform(-math.pi, math.pi), rng.uniform(-2.0, 2.0), rng.uniform(-1.3, 1.3), rng.uniform(-10.0, 10.0))
        forcing = rng.uniform(-100.0, 100.0)  # phidd in rad/s^2 for form (a), tau in N m for form (b)
        points.append((*state, forcing, *params))
    return points


@dataclasses.dataclass
class Comparison:
    """Worst relative difference from the reference method, per method, form and output."""

    n_points: int
    dps: int
    max_rel_diff: dict[str, dict[str, float]]  # method -> "form.output" -> worst |a - b| / max(|a|, |b|)

    @property
    def worst(self) -> float:
        """The worst difference over all methods and outputs."""
        return max(max(per.values()) for per in self.max_rel_diff.values())


def compare_methods(n_points: int = 200, seed: int = 1, dps: int = 40) -> Comparison:
    """Solve every method at n_points random points and compare with the reference method."""
    systems = derive_all()
    points = random_points(n_points, seed)
    worst: dict[str, dict[str, float]] = {name: {} for name in systems if name != REFERENCE_METHOD}
    with mpmath.workdps(dps):
        for form, outputs in FORM_OUTPUTS.items():
            solvers = {name: NumericSolver(system, form) for name, system in systems.items()}
            for point in points:
                args = tuple(mpmath.mpf(float(value)) for value in point)
                reference = solvers[REFERENCE_METHOD](args)
                for name in worst:
                    for label, ref, value in zip(outputs, reference, solvers[name](args)):
                        diff = abs(value - ref) / max(abs(value), abs(ref), mpmath.mpf(10) ** (-dps // 2))
                        key = f"{form}.{label}"
                        worst[name][key] = max(worst[name].get(key, 0.0), float(diff))
    return Comparison(n_points=n_points, dps=dps, max_rel_diff=worst)
