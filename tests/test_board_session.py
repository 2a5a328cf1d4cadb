"""Opening the boards: one set of rules for --port, --rig and --rig-set, the same one-line error from every command,
and nothing started (no rig, no folder) when the arguments are refused."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hil_sim.errors import ParameterError
from host.board_session import VirtualRig, parse_rig_sets, rig_choice
from host.cli import main
from host.json_file import json_ready, read_json, write_json

ONE = {"--port": None}
TWO = {"--drive-port": None, "--logger-port": None}


def test_rig_virtual_gives_its_settings_parsed():
    virtual = rig_choice("virtual", ["stop_pos_deg=41", "perturb=on", "load=landfish"], ONE)
    assert virtual == VirtualRig({"stop_pos_deg": 41.0, "perturb": True, "load": "landfish"})
    assert rig_choice("virtual", [], TWO) == VirtualRig({})


def test_ports_alone_give_no_rig():
    assert rig_choice(None, [], {"--port": "/dev/ttyUSB0"}) is None
    assert rig_choice(None, [], {"--drive-port": "/dev/ttyUSB0", "--logger-port": "/dev/ttyACM0"}) is None


@pytest.mark.parametrize(
    ("rig", "sets", "ports", "message"),
    [
        ("real", [], ONE, "--rig accepts only 'virtual', not 'real'"),
        ("virtual", [], {"--port": "/dev/ttyUSB0"}, "give either --port or --rig virtual, not both"),
        (
            "virtual",
            [],
            {"--drive-port": None, "--logger-port": "/dev/ttyACM0"},
            "give either --drive-port and --logger-port or --rig virtual, not both",
        ),
        (None, ["x=1"], {"--port": "/dev/ttyUSB0"}, "--rig-set needs --rig virtual"),
        (None, [], ONE, "give --port PATH (see `landfish devices`) or --rig virtual"),
        (
            None,
            [],
            {"--drive-port": "/dev/ttyUSB0", "--logger-port": None},
            "give both --drive-port PATH and --logger-port PATH (see `landfish devices`) or --rig virtual",
        ),
        ("virtual", ["nonsense"], ONE, "--rig-set expects NAME=VALUE, got 'nonsense'"),
    ],
)
def test_each_rule_is_one_clear_error(rig, sets, ports, message):
    with pytest.raises(ParameterError) as caught:
        rig_choice(rig, sets, ports)
    assert str(caught.value) == message


def test_rig_set_values_are_booleans_numbers_or_words():
    assert parse_rig_sets(["a=true", "b=Off", "c=2.5", "d=tail", " e = 3 "]) == {
        "a": True,
        "b": False,
        "c": 2.5,
        "d": "tail",
        "e": 3.0,
    }


@pytest.mark.parametrize(
    "argv",
    [
        ["drive", "status", "--port", "/dev/ttyNOPE0", "--rig", "virtual"],
        ["drive", "run", "--port", "/dev/ttyNOPE0", "--rig", "virtual"],
        ["logger", "status", "--port", "/dev/ttyNOPE0", "--rig", "virtual"],
        ["logs", "download", "--all", "--out", "{tmp}/logs", "--port", "/dev/ttyNOPE0", "--rig", "virtual"],
        ["trial", "--freq", "1.5", "--amp-deg", "25", "--out", "{tmp}/t", "--rig", "virtual", "--drive-port", "/dev/a"],
        ["study", "--freqs", "1.5", "--amps-deg", "25", "--out", "{tmp}/s", "--rig", "virtual", "--logger-port", "/dev/b"],
    ],
)
def test_a_port_with_rig_virtual_is_refused_the_same_way_everywhere(argv, tmp_path, capsys):
    assert main([a.replace("{tmp}", str(tmp_path)) for a in argv]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert (
        len(err) == 1 and err[0].startswith("landfish: error: give either --") and err[0].endswith(" or --rig virtual, not both")
    )
    assert list(tmp_path.iterdir()) == []  # nothing written: the rules come before anything starts


def test_json_values_are_plain_and_nan_is_null(tmp_path):
    payload = {
        "a": np.arange(3),
        "b": np.float32(0.5),
        "c": [np.nan, np.inf, 1.0],
        "d": np.bool_(False),
        "e": tmp_path / "x",
        "f": (np.int64(7),),
        2: "two",
    }
    assert json_ready(payload) == {
        "a": [0, 1, 2],
        "b": 0.5,
        "c": [None, None, 1.0],
        "d": False,
        "e": str(tmp_path / "x"),
        "f": [7],
        2: "two",
    }
    path = write_json(tmp_path / "out.json", payload)
    assert read_json(path) == {
        "a": [0, 1, 2],
        "b": 0.5,
        "c": [None, None, 1.0],
        "d": False,
        "e": str(tmp_path / "x"),
        "f": [7],
        "2": "two",
    }
    assert path.read_text().endswith("}\n")


def test_print_json_and_the_files_are_the_same_json(tmp_path, capsys):
    assert main(["params", "--set", "c1=0.5", "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["c1"] == 0.5
    write_json(tmp_path / "p.json", printed)
    assert read_json(tmp_path / "p.json") == printed
    assert read_json(tmp_path / "missing.json") is None
    (tmp_path / "list.json").write_text("[1, 2]")
    assert read_json(tmp_path / "list.json") is None
