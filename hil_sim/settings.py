"""One checker for every named setting: declared beside its dataclass field with its unit, range and default.

A settings dataclass declares each field with one of number(), whole(), flag(), choice() or text():

    supply_v: float = number(12.0, "V", ge=0, doc="battery voltage at the driver")

SettingsTable.of(what, cls) collects the declarations; its check() gives every user mistake (an unknown
name, a value of the wrong kind, one out of range) as one ParameterError line that names the setting, its
unit and what is allowed:

    tail drive parameter 'supply_v' must be >= 0 V, not -1.0
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator, Mapping

from hil_sim.errors import ParameterError

METADATA_KEY = "landfish_setting"
KINDS = ("number", "whole", "flag", "choice", "text", "times")
NO_UNIT = ("", "-")  # dimensionless: no unit shown


@dataclasses.dataclass(frozen=True)
class Setting:
    """One setting's declaration: kind, unit, range, default and meaning.

    kind: "number" (a float), "whole" (an int), "flag" (a bool), "choice" (one of choices), "text" (any
    string) or "times" (instants >= 0, from one number, "1.5,3" or a sequence; a sorted tuple). low/high bound
    a number or whole, exclusive when low_open/high_open. never: a value allowed outside the range that means
    "never" or "none" (inf for a time, -1 for a block). has_default is False for a setting whose default
    lives elsewhere (hil_sim/reference_rig.toml).
    """

    kind: str
    unit: str = ""
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    never: object = None
    choices: tuple[str, ...] = ()
    doc: str = ""
    name: str = ""
    default: object = None
    has_default: bool = False

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"setting kind {self.kind!r} is not one of {KINDS}")

    def _range(self) -> str:
        """The bounds as text: '> 0', '>= 0', 'within [0, 1)', or '' for none."""
        lo, hi = self.low, self.high
        if lo is not None and hi is not None:
            return f"within {'(' if self.low_open else '['}{lo:g}, {hi:g}{')' if self.high_open else ']'}"
        if lo is not None:
            return f"{'>' if self.low_open else '>='} {lo:g}"
        if hi is not None:
            return f"{'<' if self.high_open else '<='} {hi:g}"
        return ""

    def _unit(self) -> str:
        return "" if self.unit in NO_UNIT else self.unit

    def _never(self) -> str:
        if self.never is None:
            return ""
        value = f"{self.never:g}" if isinstance(self.never, (int, float)) else repr(self.never)
        return f" (or {value}: never)"

    def allowed(self, value: object = None) -> str:
        """What the setting accepts, in words with its unit (worded for the wrong value when one is given)."""
        if self.kind == "flag":
            return "true or false"
        if self.kind == "text":
            return "any text"
        if self.kind == "times":
            return f"a time >= 0 {self._unit()} or several separated by commas"
        if self.kind == "choice":
            named = [c for c in self.choices if c]
            words = named[0] if len(named) == 1 else f"{', '.join(named[:-1])} or {named[-1]}"
            return words + (" (or empty: none)" if "" in self.choices else "")
        unit, bounds = self._unit(), self._range()
        if self.kind == "whole":
            positive = self.low == 1 and not self.low_open and self.high is None
            words = "a positive whole number" if positive else "a whole number"
            words += f" of {unit}" if unit else ""
            return words + ("" if positive or not bounds else f" {bounds}") + self._never()
        if not bounds:
            return "a finite number" + (f" ({unit})" if unit else "") + self._never()
        if not _is_number(value):
            prefix = "a number "
        elif not math.isfinite(value):
            prefix = "a finite number "
        else:
            prefix = ""
        return f"{prefix}{bounds}{' ' + unit if unit else ''}{self._never()}"

    def _in_range(self, x: float) -> bool:
        lo, hi = self.low, self.high
        if lo is not None and (x <= lo if self.low_open else x < lo):
            return False
        return hi is None or (x < hi if self.high_open else x <= hi)

    def check(self, value: object, what: str = "setting", source: str = "") -> object:
        """value as this setting's type (float, int, bool or str); ParameterError on one line otherwise.

        what names the group in the message ("logger rig setting"); source where the value came from ("--set").
        """
        if self.kind == "text":
            return str(value)
        if self.kind == "times":
            times = _times(value)
            if times is not None:
                return times
        elif self.kind == "choice":
            if isinstance(value, str) and value in self.choices:
                return value
        elif self.kind == "flag":
            if isinstance(value, bool) or (_is_number(value) and value in (0, 1)):
                return bool(value)
        elif _is_number(value):
            if self.never is not None and value == self.never:
                return int(value) if self.kind == "whole" else float(value)
            if math.isfinite(value) and self._in_range(value):
                if self.kind == "number":
                    return float(value)
                if float(value).is_integer():
                    return int(value)
        where = f" in {source}" if source else ""
        raise ParameterError(f"{what} '{self.name}'{where} must be {self.allowed(value)}, not {value!r}")

    def default_text(self) -> str:
        """The default as a user writes it on a command line ('' when it lives elsewhere)."""
        d = self.default
        if not self.has_default:
            return ""
        if isinstance(d, bool):
            return "true" if d else "false"
        if isinstance(d, float):
            return f"{d:g}"
        if isinstance(d, tuple):
            return ",".join(f"{t:g}" for t in d) or "none"
        return str(d) if d != "" else '""'


def _is_number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _times(value: object) -> tuple[float, ...] | None:
    """Instants >= 0 from a number, a comma-separated string or a sequence, sorted; None when any is not one."""
    items = value.split(",") if isinstance(value, str) else value if isinstance(value, (tuple, list)) else [value]
    times = []
    for item in items:
        try:
            t = float(item)
        except (TypeError, ValueError):
            return None
        if isinstance(item, bool) or not (math.isfinite(t) and t >= 0):
            return None
        times.append(t)
    return tuple(sorted(times))


def _field(kind: str, default: object, **declared) -> dataclasses.Field:
    """A dataclass field carrying its Setting (named and given its default by SettingsTable.of)."""
    setting = Setting(kind, **declared)
    if default is dataclasses.MISSING:
        return dataclasses.field(metadata={METADATA_KEY: setting})
    return dataclasses.field(default=default, metadata={METADATA_KEY: setting})


def _bounds(ge, gt, le, lt) -> dict:
    if ge is not None and gt is not None or le is not None and lt is not None:
        raise ValueError("give one lower bound (ge or gt) and one upper bound (le or lt) at most")
    return {
        "low": gt if gt is not None else ge,
        "low_open": gt is not None,
        "high": lt if lt is not None else le,
        "high_open": lt is not None,
    }


def number(
    default: object = dataclasses.MISSING,
    unit: str = "-",
    *,
    ge: float | None = None,
    gt: float | None = None,
    le: float | None = None,
    lt: float | None = None,
    never: float | None = None,
    doc: str = "",
):
    """A float setting in unit, within the bounds given (ge/gt below, le/lt above); never may lie outside them."""
    return _field("number", default, unit=unit, never=never, doc=doc, **_bounds(ge, gt, le, lt))


def whole(
    default: object = dataclasses.MISSING,
    unit: str = "",
    *,
    ge: int | None = None,
    le: int | None = None,
    never: int | None = None,
    doc: str = "",
):
    """An int setting (a float with an integral value is accepted) within [ge, le]; never may lie outside them."""
    return _field("whole", default, unit=unit, never=never, doc=doc, **_bounds(ge, None, le, None))


def flag(default: bool, doc: str = ""):
    """A bool setting (0 and 1 are accepted)."""
    return _field("flag", default, doc=doc)


def choice(default: str, choices: tuple[str, ...], doc: str = ""):
    """One of a few words ("" among them for "none")."""
    return _field("choice", default, choices=tuple(choices), doc=doc)


def text(default: str, doc: str = ""):
    """Any text (a path)."""
    return _field("text", default, doc=doc)


def times(default: tuple[float, ...] = (), unit: str = "s", doc: str = ""):
    """Instants (a sorted tuple of floats >= 0; on the command line one number or several as "1.5,3")."""
    return _field("times", default, unit=unit, doc=doc)


class SettingsTable(Mapping[str, Setting]):
    """The declared settings of one group by name, and the checks they share.

    what names the group in messages ("tail drive parameter", "logger rig setting").
    """

    def __init__(self, what: str, settings: tuple[Setting, ...]):
        self.what = what
        self._settings = {s.name: s for s in settings}

    @classmethod
    def of(cls, what: str, datacls: type) -> SettingsTable:
        """The table of a dataclass whose every field was declared with number(), whole(), flag(), choice() or text()."""
        settings = []
        for f in dataclasses.fields(datacls):
            if METADATA_KEY not in f.metadata:
                raise TypeError(f"{datacls.__name__}.{f.name} has no setting declaration")
            given = f.default is not dataclasses.MISSING
            settings.append(
                dataclasses.replace(
                    f.metadata[METADATA_KEY], name=f.name, default=f.default if given else None, has_default=given
                )
            )
        return cls(what, tuple(settings))

    def __getitem__(self, name: str) -> Setting:
        return self._settings[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._settings)

    def __len__(self) -> int:
        return len(self._settings)

    def refuse_unknown(self, names, source: str = "") -> None:
        """ParameterError naming the unknown ones among names, and every known name."""
        unknown = [name for name in names if name not in self._settings]
        if unknown:
            where = f" in {source}" if source else ""
            listed = ", ".join(f"'{name}'" for name in unknown)
            raise ParameterError(
                f"unknown {self.what}{'s' if len(unknown) > 1 else ''} {listed}{where} (known: {', '.join(self._settings)})"
            )

    def check(self, name: str, value: object, source: str = "") -> object:
        """One value checked against its declaration; ParameterError for an unknown name or a bad value."""
        self.refuse_unknown((name,), source)
        return self._settings[name].check(value, self.what, source)

    def check_fields(self, obj: object) -> None:
        """Check and normalise (float, int, bool) every field of a frozen dataclass in place: its __post_init__."""
        for name, setting in self._settings.items():
            object.__setattr__(obj, name, setting.check(getattr(obj, name), self.what))

    def replace(self, obj, values: Mapping[str, object]):
        """A copy of the dataclass obj with some values changed: unknown names first, then each value, refused."""
        self.refuse_unknown(values)
        return dataclasses.replace(obj, **values)

    def markdown_rows(self, skip: tuple[str, ...] = ()) -> list[str]:
        """One markdown table row per setting (name, unit, allowed, default, meaning), as docs list them."""
        rows = []
        for name, s in self._settings.items():
            if name in skip:
                continue
            unit = "" if s.unit in NO_UNIT else s.unit
            allowed = dataclasses.replace(s, unit="").allowed(0.0)  # the unit has its own column
            rows.append(f"| `{name}` | {unit} | {allowed} | {s.default_text()} | {s.doc} |")
        return rows
