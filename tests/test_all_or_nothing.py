"""All or nothing (issue 11, part 1): a command that changes several parameters on a board changes all of them or
none, checked against the spec before anything is sent and put back when the board still refuses one."""

from __future__ import annotations

import pytest

from host.board_session import open_drive, open_logger
from host.drive_client import DriveError
from host.logger_client import LoggerError


@pytest.mark.emu
def test_a_drive_set_with_one_bad_pair_changes_nothing():
    with open_drive(None, "virtual", []) as session:
        client = session.client
        before = client.get()
        for pairs, needle in (
            ([("freq_hz", 1.0), ("bogus", 1.0)], "unknown drive parameter 'bogus'"),
            ([("freq_hz", 1.0), ("amp_deg", 90.0)], "outside"),
            ([("freq_hz", 1.0), ("freq_hz", 2.0)], "more than once"),
        ):
            with pytest.raises(DriveError, match=needle):
                client.set_all(pairs)
            assert client.get() == before
        # Running, the drive refuses amp_deg (only live parameters change mid-run); telemetry_hz, set just before,
        # gets its old value back.
        client.calibrate()
        client.request("run")
        with pytest.raises(DriveError, match="nothing was changed"):
            client.set_all([("telemetry_hz", 50), ("amp_deg", 20.0)])
        assert client.get("telemetry_hz")["telemetry_hz"] == before["telemetry_hz"]
        assert client.set_all([("telemetry_hz", 20)]) == {"telemetry_hz": 20}  # all good: all set


@pytest.mark.emu
def test_a_logger_set_with_one_bad_pair_changes_nothing():
    with open_logger(None, "virtual", []) as session:
        client = session.client
        before = client.get()
        with pytest.raises(LoggerError, match="unknown logger parameter"):
            client.set_all([("sample_hz", 100), ("nope", 1.0)])
        assert client.get() == before


@pytest.mark.emu
def test_the_cli_s_drive_set_names_the_bad_pair_in_one_line(cli):
    cli.refused("drive", "set", "freq_hz=1", "bogus=1", "--rig", "virtual", needle="unknown drive parameter 'bogus'")
