"""The one settings checker: every group's declarations, its one-line errors, and the doc table made from them."""

import dataclasses
import math
import subprocess
import sys
from pathlib import Path

import pytest

from hil_sim.errors import ParameterError
from hil_sim.params import PARAM_SPECS, Params, load_params
from hil_sim.plant.tail_drive import TAIL_DRIVE_SETTINGS, TailDriveParams
from hil_sim.rig import rig_set_doc
from hil_sim.rig.landfish_rig import LANDFISH_RIG_SETTINGS, LandfishRigOptions, LandfishRigSettings
from hil_sim.rig.logger_rig import LOGGER_RIG_SETTINGS, LoggerRigOptions
from hil_sim.settings import Setting, SettingsTable, number

ROOT = Path(__file__).resolve().parents[1]
TABLES = {
    "plant": (TAIL_DRIVE_SETTINGS, TailDriveParams),
    "logger": (LOGGER_RIG_SETTINGS, LoggerRigOptions),
    "landfish": (LANDFISH_RIG_SETTINGS, LandfishRigOptions),
    "params": (PARAM_SPECS, Params),
}


def _outside(setting: Setting) -> list[float]:
    """Values just beyond each bound of a number or whole setting, and each bound itself when it is open."""
    step = 1 if setting.kind == "whole" else 1e-9 * max(1.0, abs(setting.low or 0), abs(setting.high or 0))
    values = []
    if setting.low is not None:
        values.append(setting.low if setting.low_open else setting.low - step)
    if setting.high is not None:
        values.append(setting.high if setting.high_open else setting.high + step)
    return [v for v in values if v != setting.never]


@pytest.mark.parametrize("group", TABLES)
def test_every_field_is_declared_and_every_default_passes_its_own_check(group):
    table, cls = TABLES[group]
    assert list(table) == [f.name for f in dataclasses.fields(cls)]
    for name, setting in table.items():
        if setting.has_default:
            assert table.check(name, setting.default) == setting.default
    values = load_params().as_dict() if group == "params" else dataclasses.asdict(cls())
    for name, value in values.items():
        assert table.check(name, value) == value


@pytest.mark.parametrize("group", TABLES)
def test_a_value_beyond_a_bound_is_refused_naming_the_setting_its_unit_and_range(group):
    table, _ = TABLES[group]
    checked = 0
    for name, setting in table.items():
        for value in _outside(setting):
            with pytest.raises(ParameterError) as caught:
                table.check(name, value)
            message = str(caught.value)
            assert f"'{name}'" in message and table.what in message and "\n" not in message
            assert setting.allowed(value) in message
            if setting.unit not in ("", "-"):
                assert setting.unit in message
            checked += 1
        if setting.low is not None and not setting.low_open:
            assert table.check(name, setting.low) == setting.low  # a closed bound is allowed
    assert checked >= 5


def test_messages_read_as_a_user_needs_them():
    cases = [
        (TAIL_DRIVE_SETTINGS, "supply_v", -1.0, "tail drive parameter 'supply_v' must be >= 0 V, not -1.0"),
        (TAIL_DRIVE_SETTINGS, "gearbox_efficiency", 0.0, "'gearbox_efficiency' must be within (0, 1], not 0.0"),
        (TAIL_DRIVE_SETTINGS, "supply_v", math.nan, "must be a finite number >= 0 V, not nan"),
        (TAIL_DRIVE_SETTINGS, "supply_v", "high", "must be a number >= 0 V, not 'high'"),
        (TAIL_DRIVE_SETTINGS, "motor_seized", "yes", "'motor_seized' must be true or false, not 'yes'"),
        (TAIL_DRIVE_SETTINGS, "load", "water", "'load' must be bench or landfish, not 'water'"),
        (LOGGER_RIG_SETTINGS, "card_mb", 0.5, "logger rig setting 'card_mb' must be a positive whole number of MiB"),
        (LOGGER_RIG_SETTINGS, "card_full", -2, "'card_full' must be a whole number of blocks >= 0 (or -1: never)"),
        (LOGGER_RIG_SETTINGS, "power_cut_at_s", -1.0, "'power_cut_at_s' must be >= 0 s (or inf: never), not -1.0"),
        (LOGGER_RIG_SETTINGS, "serial_drop_rate", 1.0, "'serial_drop_rate' must be within [0, 1) per byte, not 1.0"),
        (LOGGER_RIG_SETTINGS, "imu_absent", "nose", "must be head, tail or both (or empty: none), not 'nose'"),
        (LANDFISH_RIG_SETTINGS, "imu_seed", 1.5, "virtual landfish setting 'imu_seed' must be a whole number >= 0"),
        (PARAM_SPECS, "wheel_counts_per_rev", 0, "parameter 'wheel_counts_per_rev' must be a positive whole number of counts"),
    ]
    for table, name, value, needle in cases:
        with pytest.raises(ParameterError) as caught:
            table.check(name, value)
        assert needle in str(caught.value)
    with pytest.raises(ParameterError, match=r"^unknown logger rig settings 'warp', 'nose' \(known: card_mb, "):
        LOGGER_RIG_SETTINGS.refuse_unknown(["warp", "card_mb", "nose"])
    with pytest.raises(ParameterError, match=r"^parameter 'm1' in rig.toml must be > 0 kg, not -1$"):
        PARAM_SPECS.check("m1", -1, "rig.toml")


def test_values_are_normalised_to_their_kind():
    o = LoggerRigOptions().with_overrides(
        {
            "card_mb": 128.0,
            "joint_absent": 1.0,
            "power_cut_at_s": math.inf,
            "card_full": -1.0,
            "card_image": "c.img",
            "serial_seed": 3,
        }
    )
    assert (o.card_mb, o.joint_absent, o.power_cut_at_s, o.card_full, o.card_image) == (128, True, math.inf, -1, "c.img")
    assert type(o.card_mb) is int and type(o.joint_absent) is bool and type(o.card_full) is int
    p = TailDriveParams(supply_v=12)
    assert type(p.supply_v) is float
    assert LandfishRigOptions(perturb_seed=4.0).perturb_seed == 4


def test_a_declaration_is_needed_for_every_field():
    @dataclasses.dataclass(frozen=True)
    class Half:
        a: float = number(1.0, "m", ge=0)
        b: float = 2.0

    with pytest.raises(TypeError, match="Half.b has no setting declaration"):
        SettingsTable.of("thing", Half)
    with pytest.raises(ValueError):
        number(1.0, "m", ge=0, gt=0)


def test_landfish_settings_route_each_name_to_its_group_and_refuse_the_rest():
    s = LandfishRigSettings.from_overrides({"supply_v": 11.0, "card_mb": 32, "perturb": True, "seed": 2})
    assert (s.plant.supply_v, s.plant.load, s.logger.card_mb, s.landfish.perturb) == (11.0, "landfish", 32, True)
    for hidden in ("load", "slice_ms", "run_at_s"):
        with pytest.raises(ParameterError, match=f"unknown virtual landfish setting '{hidden}'"):
            LandfishRigSettings.from_overrides({hidden: 1})
    with pytest.raises(ParameterError, match="^tail drive parameter 'supply_v' must be >= 0 V, not -3.0$"):
        LandfishRigSettings.from_overrides({"supply_v": -3.0})


def test_a_bad_rig_set_on_the_command_line_is_one_line_with_unit_and_range():
    result = subprocess.run(
        [sys.executable, "-m", "host.cli", "drive", "status", "--rig", "virtual", "--rig-set", "supply_v=-1"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    lines = result.stderr.strip().splitlines()
    assert result.returncode != 0 and len(lines) == 1, result.stderr
    assert "tail drive parameter 'supply_v' must be >= 0 V, not -1.0" in lines[0]


def test_the_trial_doc_lists_every_rig_set_name_as_declared():
    text = rig_set_doc.DOC_PATH.read_text()
    assert text == rig_set_doc.update_doc(text), "run: python -m hil_sim.rig.rig_set_doc"
    assert rig_set_doc.main(["--check"]) == 0
    table = rig_set_doc.rig_set_table()
    for name in [*TAIL_DRIVE_SETTINGS, *LOGGER_RIG_SETTINGS, *LANDFISH_RIG_SETTINGS, "seed"]:
        reachable = name not in ("load", "slice_ms", "run_at_s", "run_off_s")
        assert (f"| `{name}` |" in table) == reachable, name
    assert "| `supply_v` | V | >= 0 | 12 | battery voltage at the VNH5019 |" in table


def test_a_stale_doc_table_is_found(tmp_path, monkeypatch):
    stale = tmp_path / "trial.md"
    stale.write_text(rig_set_doc.DOC_PATH.read_text().replace("| `card_mb` | MiB |", "| `card_mb` | GiB |"))
    monkeypatch.setattr(rig_set_doc, "DOC_PATH", stale)
    assert rig_set_doc.main(["--check"]) == 1
    assert rig_set_doc.main([]) == 0 and rig_set_doc.main(["--check"]) == 0
    assert "| `card_mb` | MiB |" in stale.read_text()
