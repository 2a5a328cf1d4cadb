"""Rig and model parameters: one TOML file of defaults, overridable by a file and NAME=VALUE pairs."""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path

import numpy as np

from hil_sim.errors import ParameterError
from hil_sim.settings import SettingsTable, number, whole

DEFAULT_PARAMS_PATH = Path(__file__).with_name("reference_rig.toml")

# The order of the parameter vector `p` that the generated right-hand sides read.
MODEL_PARAM_ORDER = ("m1", "m2", "l1", "l2", "I1", "I2", "g", "Cd1", "Cd2", "mu_k", "eps_v", "c1", "c2", "k1")


@dataclasses.dataclass(frozen=True)
class Params:
    """All rig constants in SI units, declared with their units and ranges; reference_rig.toml gives their values."""

    m1: float = number(unit="kg", gt=0, doc="head mass")
    m2: float = number(unit="kg", gt=0, doc="tail mass")
    l1: float = number(unit="m", gt=0, doc="head centre of mass to the joint")
    l2: float = number(unit="m", gt=0, doc="tail centre of mass to the joint")
    I1: float = number(unit="kg m^2", gt=0, doc="head yaw inertia")
    I2: float = number(unit="kg m^2", gt=0, doc="tail yaw inertia")
    g: float = number(unit="m/s^2", gt=0, doc="gravity")
    Cd1: float = number(unit="kg/m", ge=0, doc="quadratic drag on the head")
    Cd2: float = number(unit="kg/m", ge=0, doc="quadratic drag on the tail")
    mu_k: float = number(unit="-", ge=0, doc="rolling (Coulomb) resistance coefficient")
    eps_v: float = number(unit="m/s", gt=0, doc="velocity scale of the smoothed sign in the Coulomb term")
    c1: float = number(unit="N s/m", ge=0, doc="viscous rolling loss of the head's wheels")
    c2: float = number(unit="N s/m", ge=0, doc="viscous rolling loss of the tail's wheel")
    k1: float = number(unit="N m/rad", ge=0, doc="torsional spring pulling the head heading to 0")
    wheel_diameter: float = number(unit="m", gt=0, doc="wheel diameter")
    wheel_counts_per_rev: int = whole(unit="counts", ge=1, doc="encoder counts per wheel revolution (4x)")
    track_width: float = number(unit="m", gt=0, doc="distance between the two front wheels")
    gear_motor_teeth: int = whole(unit="teeth", ge=1, doc="teeth on the gearmotor's output gear")
    gear_tail_teeth: int = whole(unit="teeth", ge=1, doc="teeth on the tail's gear")

    @property
    def gear_ratio(self) -> float:
        """Motor-gear turns per tail turn (95/35 for the reference rig)."""
        return self.gear_tail_teeth / self.gear_motor_teeth

    def model_vector(self) -> np.ndarray:
        """The model parameters as a float64 vector in MODEL_PARAM_ORDER."""
        return np.array([getattr(self, name) for name in MODEL_PARAM_ORDER], dtype=np.float64)

    def as_dict(self) -> dict[str, float]:
        """Every parameter by name."""
        return dataclasses.asdict(self)

    def replace(self, **values: float) -> Params:
        """A copy with some values changed, validated like a parameter file."""
        merged = self.as_dict()
        for name, value in values.items():
            merged[name] = _checked(name, value, "replace()")
        return Params(**merged)


# Every parameter's unit and range (the defaults are hil_sim/reference_rig.toml's).
PARAM_SPECS = SettingsTable.of("parameter", Params)


def _checked(name: str, value: object, source: str) -> float | int:
    """Validate one parameter value against its declaration; return it as float (or int for counts)."""
    return PARAM_SPECS.check(name, value, source)


def _read_toml(path: Path) -> dict[str, object]:
    """The top-level table of a TOML parameter file."""
    try:
        with open(path, "rb") as handle:
            return tomllib.load(handle)
    except FileNotFoundError:
        raise ParameterError(f"parameter file not found: {path}") from None
    except IsADirectoryError:
        raise ParameterError(f"parameter file is a directory: {path}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"parameter file {path} is not valid TOML: {exc}") from None


def parse_assignment(text: str) -> tuple[str, float]:
    """Split 'NAME=VALUE' into a name and a number, with a clear error otherwise."""
    name, sep, raw = text.partition("=")
    name, raw = name.strip(), raw.strip()
    if not sep or not name or not raw:
        raise ParameterError(f"--set expects NAME=VALUE, got '{text}'")
    try:
        value = float(raw)
    except ValueError:
        raise ParameterError(f"--set {name}: '{raw}' is not a number") from None
    return name, value


def load_params(path: str | Path | None = None, overrides: list[str] | tuple[str, ...] = ()) -> Params:
    """Load the defaults, then an optional TOML file (any subset of names), then NAME=VALUE overrides.

    Raises ParameterError naming the offending file, name and value; nothing is partially applied.
    """
    defaults = _read_toml(DEFAULT_PARAMS_PATH)
    values = {name: _checked(name, value, str(DEFAULT_PARAMS_PATH)) for name, value in defaults.items()}
    missing = set(PARAM_SPECS) - set(values)
    if missing:
        raise ParameterError(f"{DEFAULT_PARAMS_PATH} lacks {', '.join(sorted(missing))}")
    if path is not None:
        for name, value in _read_toml(Path(path)).items():
            values[name] = _checked(name, value, str(path))
    for text in overrides:
        name, value = parse_assignment(text)
        values[name] = _checked(name, value, "--set")
    return Params(**values)
