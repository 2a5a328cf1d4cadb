"""Card stalls: the rig's card_stall_* settings, then the real Mega ELF logging at 200 Hz with both IMUs through
stalls the SD spec allows. A stall the ring rides out loses nothing; a longer one loses ticks that the stop reply,
the log's card_slow event, its blocks' drop counts and the reader all count alike, and nothing in the file breaks."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hil_sim.errors import ParameterError
from hil_sim.plant.wheels import SpeedProfile, WheelEncoder, WheelSet
from hil_sim.rig.logger_rig import LoggerRig, LoggerRigOptions, find_logger_firmware
from host.board_session import connect_logger
from host.logs import parse_log

LANDFISH = str(Path(sys.executable).with_name("landfish"))
CPR = 20480
RATE_HZ = 200
PERIOD_US = 1_000_000 // RATE_HZ
MOVE_S = (1.0, 3.4)  # rig times the wheels turn, then ramp down in 0.2 s
REST_S = 3.8  # the wheels stand still from here on


def test_stall_settings_are_checked():
    o = LoggerRigOptions().with_overrides({"card_stall_ms": 250.0, "card_stall_at_s": "3, 1.5"})
    assert o.card_stall_at_s == (1.5, 3.0)
    assert LoggerRigOptions(card_stall_ms=500, card_stall_at_s=2.0).card_stall_at_s == (2.0,)
    o = LoggerRigOptions().with_overrides({"card_stall_ms": 100.0, "card_stall_every": 40.0, "card_stall_seed": 3.0})
    assert o.card_stall_every == 40 and o.card_stall_seed == 3
    for values, needle in (
        ({"card_stall_every": 3}, "need card_stall_ms > 0"),
        ({"card_stall_ms": 300.0}, "card_stall_ms needs a pattern"),
        ({"card_stall_ms": 300.0, "card_stall_chance": 2.0}, r"within \[0, 1\] per block"),
        ({"card_stall_ms": 300.0, "card_stall_at_s": "1,x"}, "several separated by commas"),
        ({"card_stall_ms": 300.0, "card_stall_at_s": -1.0}, "time >= 0"),
        ({"card_stall_ms": -5.0, "card_stall_every": 2}, ">= 0"),
        ({"card_stall_ms": 9.0, "card_stall_every": 1.5}, "whole number"),
    ):
        with pytest.raises(ParameterError, match=needle):
            LoggerRigOptions().with_overrides(values)


def test_a_bad_stall_setting_on_the_command_line_is_one_clear_line():
    run = subprocess.run(
        [LANDFISH, "logger", "status", "--rig", "virtual", "--rig-set", "card_stall_ms=300"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode != 0 and "Traceback" not in run.stderr
    assert "card_stall_ms needs a pattern" in run.stderr and len(run.stderr.strip().splitlines()) == 1


@pytest.fixture(scope="module")
def logger_firmware():
    find_logger_firmware()  # `make test` builds it first: a missing ELF is a failure (LandfishError), not a skip


def stall_trial(tmp_path, until_s: float, watch=None, **stall) -> dict:
    """A 200 Hz log with both IMUs every tick and the wheels turning, on a card that stalls as `stall` says (rig
    settings); stepped to rig time until_s, stopped, downloaded. watch(rig) runs on the way (card counters)."""
    rig = LoggerRig(LoggerRigOptions(**stall))
    with rig, connect_logger(rig) as session:
        client = session.client
        for name, value in (("sample_hz", RATE_HZ), ("imu_div", 1), ("file_mb", 1)):
            client.set(name, value)
        started = client.start("STALL")
        assert rig.time_s < MOVE_S[0]  # the script below is in rig time, from before the wheels move
        rig.wheels = WheelSet(
            [WheelEncoder(SpeedProfile.trapezoids([(MOVE_S[1] - MOVE_S[0], w)], MOVE_S[0], 0.2), CPR) for w in (9.0, -7.5, 6.0)]
        )
        seen = watch(rig) if watch else None
        rig.step_to(until_s)
        stopped = client.stop()
        result = client.download(started["file"], tmp_path)
        log = parse_log(result.path.read_bytes())
        trial = {
            "stopped": stopped,
            "result": result,
            "log": log,
            "stalls": list(rig.stalls_done),
            "seen": seen,
            "rest_truth": rig.wheel_counts_at(REST_S),
        }
    enc = log["enc"]
    trial["t_us"] = enc.raw["t_us"].astype(np.int64)
    trial["last_counts"] = np.array([int(enc.raw[f"wheel_{n}_counts"][-1]) for n in ("fl", "fr", "r")])
    return trial


def assert_log_sound(trial) -> None:
    """The file verifies end to end, every block is valid, and the counts at rest are the wheels' true counts."""
    report = trial["log"].report
    assert trial["result"].verified and report.clean and report.bad_blocks == 0 and not report.missing_blocks
    assert f"{report.file_crc32:08x}" == str(trial["stopped"]["crc32"]).lower()
    assert np.array_equal(trial["last_counts"], trial["rest_truth"])  # not one edge lost, through the stall too
    assert np.abs(trial["last_counts"]).min() > 20_000  # and the wheels really turned


def card_slow_events(log):
    return [e for e in log.events if e.kind == "error" and e.code == "card_slow"]


@pytest.mark.emu
def test_stalls_of_250_ms_every_60th_block_lose_nothing(logger_firmware, tmp_path):
    """250 ms: the SD spec's longest block write busy on SDHC. The ring's 8 blocks ride it out, every time."""

    def watch(rig):
        rig.step_to(1.5)
        before, blocks = len(rig.stalls_done), []
        while len(rig.stalls_done) == before:  # the first stall while logging
            rig.step()
        t_stall = rig.stalls_done[-1]
        for dt in (0.05, 0.24, 0.30):
            rig.step_to(t_stall + dt)
            blocks.append(rig.card.blocks_written)
        return t_stall, blocks

    trial = stall_trial(tmp_path, REST_S + 0.2, watch, card_stall_ms=250.0, card_stall_every=60)
    log, stopped = trial["log"], trial["stopped"]
    assert len(trial["stalls"]) >= 2  # about 28.6 blocks a second: a stall every 2.1 s
    _, blocks = trial["seen"]
    assert blocks[1] == blocks[0]  # the card took nothing for 250 ms ...
    assert blocks[2] - blocks[1] >= 8  # ... then the ring's blocks went out at once
    assert stopped["overruns"] == 0 and log.report.dropped_records == 0 and not log.report.drops
    assert not card_slow_events(log)
    steps = np.diff(trial["t_us"])
    assert np.abs(steps - PERIOD_US).max() <= 25  # every tick there, evenly spaced
    assert len(log["imu_head"]) == len(log["imu_tail"]) == len(log["enc"]) == int(stopped["samples"])
    assert_log_sound(trial)


@pytest.mark.emu
def test_a_500_ms_stall_loses_ticks_that_are_counted_everywhere_and_corrupts_nothing(logger_firmware, tmp_path):
    """500 ms: the worst SdFat users report. Longer than the ring holds at 200 Hz with both IMUs (about 270 ms)."""
    trial = stall_trial(tmp_path, REST_S + 0.2, card_stall_ms=500.0, card_stall_at_s=2.0)
    log, stopped = trial["log"], trial["stopped"]
    assert len(trial["stalls"]) == 1 and 2.0 <= trial["stalls"][0] < 2.05
    lost = int(stopped["overruns"])
    assert 40 <= lost <= 50  # about 500 - 270 ms of 5 ms ticks
    steps = np.diff(trial["t_us"])
    gap = np.flatnonzero(steps > PERIOD_US + 25)
    assert gap.size == 1 and round(steps[gap[0]] / PERIOD_US) - 1 == lost  # one hole, exactly the lost ticks
    assert np.abs(np.delete(steps, gap) - PERIOD_US).max() <= 25
    (event,) = card_slow_events(log)
    assert event.value == lost and abs(int(event.t_us) - int(trial["t_us"][gap[0]] + PERIOD_US)) <= 25
    assert log.report.dropped_records == 3 * lost  # an enc and two IMU records a tick
    ((seq, _, records),) = log.report.drops
    assert records == 3 * lost and seq > 6  # the reader: the data block after the hole carries them
    assert f"records dropped by the logger: {3 * lost}" in log.report.lines()
    assert int(stopped["samples"]) == len(log["enc"]) == len(log["imu_head"]) == len(log["imu_tail"])
    assert_log_sound(trial)  # the hole is in the data, not in the file
