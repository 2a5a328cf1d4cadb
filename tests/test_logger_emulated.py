"""The logger rig: scripted wheels and rig options on their own, then the real Mega ELF in the emulator, driven
through the host client and checked the way a user would: the log against the rig's truth, the card image through
mtools and fsck.fat, faults (power cut, card removed or full, write errors, a noisy link) and what survives them."""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest

from hil_sim.errors import LandfishError, ParameterError
from hil_sim.plant.encoder import count_levels
from hil_sim.plant.wheels import SpeedProfile, WheelEncoder, WheelSet
from hil_sim.rig.logger_rig import (
    F_CPU_HZ,
    LoggerRig,
    LoggerRigOptions,
    card_layout,
    find_logger_firmware,
    make_card_image,
    mtools,
)
from host.board_session import connect_logger
from host.logger_client import DownloadError, LoggerError, UnsafeNameError
from host.logs import parse_log
from host.transport import RigLine

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from tools.logfmt_tool import sample_logs  # noqa: E402

LANDFISH = str(Path(sys.executable).with_name("landfish"))
CPR = 20480


# ---- the wheels (no emulator)


def test_wheel_edges_chain_exactly_through_reversals():
    profile = SpeedProfile([(0, 0), (0.1, 12), (0.5, 12), (0.7, -8), (1.0, -8), (1.1, 0)])
    for direction in (1, -1):
        enc = WheelEncoder(profile, CPR, direction)
        a, b = enc.levels_at(0.0)
        count, last_cycle, slice_cycles = 0, 0, 16_000
        for i in range(1200):
            cycles, channels, levels = enc.edges(i * slice_cycles, (i + 1) * slice_cycles, F_CPU_HZ)
            assert np.all(np.diff(cycles) >= 0) and (cycles.size == 0 or cycles[0] > last_cycle - 1)
            for channel, level in zip(channels.tolist(), levels.tolist()):
                before = (a, b)
                a, b = (level, b) if channel == 0 else (a, level)
                assert (a, b) != before  # one channel changes per edge
                step = 1 if count_levels(count + 1) == (a, b) else -1
                assert count_levels(count + step) == (a, b)  # and the state moves by one count
                count += step
            if cycles.size:
                last_cycle = int(cycles[-1])
            assert count == enc.counts_at((i + 1) * slice_cycles / F_CPU_HZ)
        # 0.1 s ramp, 0.4 s at 12 rad/s, the reversal ramp to -8 and 0.3 s back, then the ramp to rest
        angle = 0.5 * 12 * 0.1 + 12 * 0.4 + (0.5 * 12 * 0.12 - 0.5 * 8 * 0.08) - 8 * 0.3 - 0.5 * 8 * 0.1
        assert profile.angle_rad(2.0) == pytest.approx(angle)
        assert count == direction * math.floor(angle / (2 * math.pi) * CPR + 0.5)


def test_each_edge_changes_the_count_at_its_own_cycle():
    enc = WheelEncoder(SpeedProfile.trapezoids([(0.5, 9.0), (0.5, -4.0)], start_s=0.05, ramp_s=0.1), CPR)
    cycles, _, _ = enc.edges(0, round(1.3 * F_CPU_HZ), F_CPU_HZ)
    after, before = enc.counts_at(cycles / F_CPU_HZ), enc.counts_at((cycles - 1) / F_CPU_HZ)
    assert np.all(np.abs(after - before) == 1)
    assert cycles.size > 20_000


def test_wheel_set_merges_three_encoders_on_port_k():
    wheels = WheelSet([WheelEncoder(SpeedProfile.constant(w), CPR) for w in (3.0, -2.0, 1.0)])
    cycles, ports, pins, levels = wheels.edges(0, 160_000, F_CPU_HZ)
    assert np.all(np.diff(cycles) >= 0) and set(ports.tolist()) == {ord("K")} and set(pins.tolist()) == set(range(6))
    per_pin = {p: int((pins == p).sum()) for p in range(6)}
    edges_per_wheel = [per_pin[0] + per_pin[1], per_pin[2] + per_pin[3], per_pin[4] + per_pin[5]]
    assert edges_per_wheel == [abs(c) for c in wheels.counts_at(0.01)]


def test_rig_options_are_checked():
    o = LoggerRigOptions().with_overrides({"imu_absent": "tail", "card_full": 5000.0, "serial_drop_rate": 1e-4})
    assert o.imu_absent == "tail" and o.card_full == 5000 and o.serial_faulty
    for values, needle in (
        ({"warp": 1}, "unknown logger rig setting"),
        ({"imu_absent": "nose"}, "head, tail or both"),
        ({"serial_corrupt_rate": 2.0}, r"within \[0, 1\) per byte"),
        ({"power_cut_at_s": -1.0}, ">= 0 s"),
        ({"card_mb": 0.5}, "whole number"),
    ):
        with pytest.raises(ParameterError, match=needle):
            LoggerRigOptions().with_overrides(values)


def test_card_image_is_fat32_and_holds_the_files_given(tmp_path):
    image = make_card_image(tmp_path / "card.img", 64, {"LOG00001.BIN": b"x" * 5000})
    assert image.stat().st_size == 64 << 20 and image.stat().st_blocks * 512 < 4 << 20  # sparse
    layout = card_layout(image)
    assert layout.fat_count == 2 and layout.root_cluster == 2 and layout.data_block > layout.fat_block
    assert mtools(["mcopy", "::LOG00001.BIN", "-"], image, binary=True) == b"x" * 5000
    assert subprocess.run(["fsck.fat", "-n", str(image)], capture_output=True).returncode == 0


@pytest.fixture(scope="module")
def echo_elf(tmp_path_factory):
    """The emulator tests' UART echo firmware for the Mega at the logger's 1,000,000 baud."""
    assert shutil.which("avr-gcc"), "avr-gcc is missing: run tools/setup_debian.sh"
    elf = tmp_path_factory.mktemp("echo") / "uart_echo.elf"
    subprocess.run(
        [
            "avr-gcc",
            "-mmcu=atmega2560",
            f"-DF_CPU={F_CPU_HZ}UL",
            "-DFIXTURE_BAUD=1000000UL",
            "-Os",
            "-o",
            str(elf),
            str(ROOT / "tests" / "emu_fixtures" / "uart_echo.c"),
        ],
        check=True,
    )
    return elf


def _echo(rig, payload: bytes) -> bytes:
    """Send payload through the rig's link (its serial faults included) to the echo firmware, on the virtual clock;
    what comes back until the line goes quiet."""
    line = RigLine(rig, rig, "virtual echo", timeout_s=1.0)
    assert line.read_line(5.0) == b"ready"
    for i in range(0, len(payload), 128):  # paced: the echo's ring holds 256 bytes
        line.write_line(payload[i : i + 128])
        line.sleep(0.002)
    got = bytearray()
    while chunk := line.read_exact(4096, 1.0):
        got += chunk
    return bytes(got)


@pytest.mark.emu
@pytest.mark.parametrize("kind", ["corrupt", "drop"])
def test_serial_relay_flips_and_drops_bytes_at_its_rate(echo_elf, kind):
    rate = 2e-3
    options = LoggerRigOptions(
        serial_faults="to_host",
        serial_seed=9,
        **({"serial_corrupt_rate": rate} if kind == "corrupt" else {"serial_drop_rate": rate}),
    )
    payload = bytes((7 * i + 1) % 256 if i % 128 else 10 for i in range(1, 16_385))
    with LoggerRig(options, elf=echo_elf) as rig:
        got = _echo(rig, payload)
        counts = rig.faults.counts
    n = counts["to_host_bytes"] - len(b"ready\n")
    assert n == len(payload)
    if kind == "corrupt":
        assert len(got) == len(payload)  # a flipped byte is still a byte
        differing = sum(a != b for a, b in zip(got, payload))
        assert differing == counts["to_host_flipped"] and abs(differing - rate * n) < 5 * math.sqrt(rate * n)
    else:
        assert len(got) == len(payload) - counts["to_host_dropped"]
        assert abs(counts["to_host_dropped"] - rate * n) < 5 * math.sqrt(rate * n)
    assert counts["to_logger_flipped"] == counts["to_logger_dropped"] == 0  # only the direction asked for


# ---- the real logger firmware


def _firmware_answers() -> str | None:
    """None when the ELF is the logger firmware (it answers `id` as mega_logger), else why not."""
    try:
        elf = find_logger_firmware()
    except LandfishError as exc:
        return str(exc)
    with LoggerRig(LoggerRigOptions(card_mb=40), elf=elf) as rig:
        rig.step_to(0.3)
        rig.chip.uart_write(b"id\n")
        rig.step_to(0.5)
        out = rig.chip.uart_read()
    return None if b"board=mega_logger" in out else f"{elf} does not answer `id` as mega_logger (got {out[:60]!r})"


@pytest.fixture(scope="module")
def logger_firmware():
    why = _firmware_answers()
    if why is not None:
        # `make test` builds the firmware first: a missing or wrong ELF is a failure, not a skip.
        pytest.fail(f"the logger firmware is missing or does not answer (run `make firmware`): {why}")


def start_held(session, trial_id, **params):
    """Set params and start a log: (start reply, the first whole millisecond of rig time after it).

    The rig is on the host's virtual clock (connect_logger): it stands still between the client's waits, so a script of
    wheel motion, RUN edges and faults set from here on starts exactly there, and rig.step_to() runs it.
    """
    client = session.client
    for name, value in params.items():
        client.set(name, value)
    started = client.start(trial_id)
    return started, math.ceil(session.rig.time_s * 1000) / 1000  # a whole millisecond: script times fall on cycles


def card_file(rig, name, tmp_path) -> bytes:
    """A file as mtools reads it from the card image (what a card reader on a PC would give)."""
    rig.flush_card()
    out = tmp_path / f"mtools-{name}"
    mtools(["mcopy", "-n", f"::{name}", str(out)], rig.image_path)
    return out.read_bytes()


def fsck_clean(image) -> str:
    result = subprocess.run(["fsck.fat", "-n", str(image)], capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
    return result.stdout


def clock_offset_s(log, run_at_s, run_off_s=None) -> float:
    """Firmware time minus rig time, from the RUN line's edges (the rig drove them at run_at_s and run_off_s exactly).

    The firmware's clock starts a few milliseconds after reset (its time base is set up in setup()), so the offset is
    not zero, but it is one constant: the clock runs at the emulation's rate.
    """
    edges = {e.value: e.t_us * 1e-6 for e in log.events if e.kind == "run_edge"}
    assert 1 in edges, "the log has no RUN edge"
    offset = edges[1] - run_at_s
    assert abs(offset) < 0.02, f"the firmware's clock is {offset * 1e3:.1f} ms off the emulation's"
    if run_off_s is not None and 0 in edges:
        # The same offset at the far end, so no drift (1 ppm would be 3 us here); each edge's t_us may wait a few
        # microseconds behind another interrupt (the sample tick, I2C), as the samples' own jitter does.
        assert abs(edges[0] - run_off_s - offset) < 10e-6
    return offset


def best_latch_lag(rig, t_rig, logged) -> tuple[float, float]:
    """(lag s, share of samples whose three counts all equal the truth at t + lag), for the best lag in +-10 us.

    The firmware counts from the log's first sample, so both sides count from there.
    """
    best = (0.0, -1.0)
    logged = logged - logged[0]
    for lag_s in np.arange(-10e-6, 10.01e-6, 0.25e-6):
        truth = rig.wheel_counts_at(t_rig + lag_s)
        share = float(np.mean(np.all(logged == truth - truth[0], axis=1)))
        if share > best[1]:
            best = (float(lag_s), share)
    return best


def assert_counts_are_the_truth(rig, t_rig, logged, latch_window_s=3e-6, min_exact=0.99) -> None:
    """Every sample's three counts are the counts the wheels really turned at its latch instant.

    The sample interrupt latches the counts a fixed few microseconds from its t_us (and the clocks are aligned on the
    RUN interrupt's t_us): that delay is found, then each sample must equal the truth at some instant within
    latch_window_s of it (an edge that lands inside the interrupt's own few cycles may fall either side). A missed or
    extra edge would leave every later sample off, and the counts at rest with it. min_exact: the share of samples
    that must be exact at the one best delay (t_us has 1 us steps, so fast wheels make some samples miss it).
    """
    lag_s, exact = best_latch_lag(rig, t_rig, logged)
    rel = logged - logged[0]
    windows = np.linspace(-latch_window_s, latch_window_s, 13)
    truths = [rig.wheel_counts_at(t_rig + lag_s + dt) for dt in windows]
    bad = None
    for first in {tuple(t[0]) for t in truths}:  # the first sample's own latch instant, which the others count from
        ok = np.zeros(rel.shape, dtype=bool)
        for truth in truths:
            ok |= rel == truth - np.array(first)
        if bad is None or (~ok.all(axis=1)).sum() < bad.sum():
            bad = ~ok.all(axis=1)
    assert not bad.any(), (
        f"{bad.sum()} samples are not the truth (first at {t_rig[bad][0]:.4f} s; at the best "
        f"latch delay {lag_s * 1e6:+.2f} us {exact:.4f} of all samples are exact)"
    )
    assert exact > min_exact


MOVES_S = 2.6  # the wheels' script below lasts this long


def moving_wheels(start_s: float) -> WheelSet:
    """All three wheels at once, at different speeds and directions, with reversals, from start_s on."""
    return WheelSet(
        [
            WheelEncoder(SpeedProfile.trapezoids([(0.8, 7.0), (0.8, -5.0), (0.6, 2.5)], start_s, 0.15), CPR),
            WheelEncoder(SpeedProfile.trapezoids([(1.0, -6.0), (1.0, 4.0)], start_s + 0.1, 0.2), CPR),
            WheelEncoder(SpeedProfile.trapezoids([(0.4, 4.0), (0.4, -4.0)] * 3, start_s, 0.1), CPR),
        ]
    )


@pytest.fixture(scope="module", params=["ls7366r", "none"])
def wheel_trial(logger_firmware, tmp_path_factory, request):
    """One 200 Hz trial with the three wheels moving (reversals), downloaded over serial and read from the card; the
    wheels on the LS7366R counters, then on port K (the firmware's own 4x decoder)."""
    tmp = tmp_path_factory.mktemp("wheel_trial")
    rig = LoggerRig(LoggerRigOptions(wheel_counters=request.param))
    with connect_logger(rig) as session:
        started, t0 = start_held(session, "T1", sample_hz=200, imu_div=1, file_mb=1)
        script = {"run_at_s": t0 + 0.05, "moves_start_s": t0 + 0.35}  # rig times, from the log's start
        script["moves_end_s"] = script["moves_start_s"] + MOVES_S
        script["run_off_s"] = script["moves_end_s"] + 0.1
        rig.wheels = moving_wheels(script["moves_start_s"])  # at rest until then: the counts stay 0 up to there
        rig.set_run(1, at_s=script["run_at_s"])
        rig.set_run(0, at_s=script["run_off_s"])
        rig.step_to(script["moves_end_s"] + 0.4)
        stopped = session.client.stop()
        entry = session.client.entry(started["file"])
        downloaded = session.client.download(started["file"], tmp)
        on_card = card_file(rig, started["file"], tmp)
    yield {
        "rig": rig,
        "started": started,
        "stopped": stopped,
        "entry": entry,
        "download": downloaded,
        "serial": (tmp / started["file"]).read_bytes(),
        "card": on_card,
        **script,
    }
    rig.close()


@pytest.mark.emu
def test_wheel_counts_equal_the_truth_at_every_sample(wheel_trial):
    log = parse_log(wheel_trial["serial"])
    rig = wheel_trial["rig"]
    enc = log["enc"]
    offset = clock_offset_s(log, wheel_trial["run_at_s"], wheel_trial["run_off_s"])
    t_rig = enc.raw["t_us"].astype(np.int64) * 1e-6 - offset
    moves_end_s = wheel_trial["moves_end_s"]
    assert t_rig[0] < wheel_trial["moves_start_s"] - 0.1 and t_rig[-1] > moves_end_s + 0.1  # spans all the motion
    truth0 = rig.wheel_counts_at(t_rig[0])
    logged = np.stack([enc.raw[f"wheel_{n}_counts"] for n in ("fl", "fr", "r")], axis=1).astype(np.int64)
    logged = logged - logged[0] + truth0  # the firmware counts from the log's first sample
    # Each sample equals the truth within its latch window, and the counts at rest are exact (below): no count lost.
    # At one single best delay fewer are exact than at rest: t_us has 1 us steps, and the tick reads its clock 0 or 5
    # cycles after the latch as the core was awake or asleep (the datasheet's wake-up), so a sample whose latch falls
    # in the microsecond before an edge reads the truth a hair later or earlier.
    assert_counts_are_the_truth(rig, t_rig, logged, min_exact=0.9)
    at_rest = t_rig > moves_end_s
    assert np.array_equal(logged[at_rest], np.broadcast_to(rig.wheel_counts_at(moves_end_s), logged[at_rest].shape))
    moved = np.abs(np.diff(logged, axis=0)).sum(axis=0)
    assert np.all(moved > 20_000)  # every wheel really turned (and reversed)
    decoder = {"ls7366r": "1", "none": "0"}[rig.options.wheel_counters]
    assert log.header.cal["wheel_decoder"] == decoder  # the header says what counted them


FAST_RAD_S = 52.0  # 1.82 m/s on the 70 mm wheels: 169,500 edges/s per wheel at 20,480 counts per revolution


@pytest.fixture(scope="module")
def fast_trial(logger_firmware, tmp_path_factory):
    """The top of the paper's range and beyond: all three wheels at 1.82 m/s (two forward, one back) for 1.5 s, at
    200 Hz with both IMUs, on the LS7366R counters."""
    tmp = tmp_path_factory.mktemp("fast_trial")
    rig = LoggerRig(LoggerRigOptions())
    with connect_logger(rig) as session:
        assert session.client.status()["wheels"] == "ls7366r_x4"
        started, t0 = start_held(session, "FAST", sample_hz=200, imu_div=1, file_mb=2)
        script = {"run_at_s": t0 + 0.05, "moves_start_s": t0 + 0.3}
        script["moves_end_s"] = script["moves_start_s"] + 1.8
        script["run_off_s"] = script["moves_end_s"] + 0.05
        rig.wheels = WheelSet(
            [
                WheelEncoder(SpeedProfile.trapezoids([(1.5, sign * FAST_RAD_S)], script["moves_start_s"], 0.3), CPR)
                for sign in (1, 1, -1)
            ]
        )
        rig.set_run(1, at_s=script["run_at_s"])
        rig.set_run(0, at_s=script["run_off_s"])
        rig.step_to(script["moves_end_s"] + 0.2)
        stopped = session.client.stop()
        session.client.download(started["file"], tmp)
    yield {"rig": rig, "stopped": stopped, "log": parse_log((tmp / started["file"]).read_bytes()), **script}
    rig.close()


@pytest.mark.emu
def test_counters_count_every_edge_at_1_8_m_s_with_both_imus(fast_trial):
    log, rig = fast_trial["log"], fast_trial["rig"]
    enc = log["enc"]
    offset = clock_offset_s(log, fast_trial["run_at_s"], fast_trial["run_off_s"])
    t_rig = enc.raw["t_us"].astype(np.int64) * 1e-6 - offset
    logged = np.stack([enc.raw[f"wheel_{n}_counts"] for n in ("fl", "fr", "r")], axis=1).astype(np.int64)
    logged = logged - logged[0] + rig.wheel_counts_at(t_rig[0])
    # 507,000 edges/s in all against t_us's 1 us steps: about one sample in five has an edge inside its last
    # microsecond, so it equals the truth within the latch window but not at the one best delay.
    assert_counts_are_the_truth(rig, t_rig, logged, min_exact=0.6)
    at_rest = t_rig > fast_trial["moves_end_s"]
    assert at_rest.sum() > 20  # and once the wheels stop, every count is exact: not one of the 763,000 edges lost
    assert np.array_equal(logged[at_rest], np.broadcast_to(rig.wheel_counts_at(fast_trial["moves_end_s"]), logged[at_rest].shape))
    rate = np.abs(np.diff(logged, axis=0)).max(axis=0) * 200
    assert np.all(rate > 165_000)  # each wheel really ran at over 165,000 edges/s
    assert fast_trial["stopped"]["overruns"] == 0 and log.report.dropped_records == 0
    assert log.report.records["imu_head"] == log.report.records["imu_tail"] == len(enc)  # both IMUs on every tick
    assert not [e for e in log.events if e.kind == "error"]
    assert log.header.cal["wheel_decoder"] == "1"


@pytest.mark.emu
def test_samples_are_evenly_spaced_at_the_rate_with_no_overruns(wheel_trial):
    log = parse_log(wheel_trial["serial"])
    t_us = log["enc"].raw["t_us"].astype(np.int64)
    period_us = 1_000_000 // 200
    assert log.header.rate_hz == 200
    n = np.arange(t_us.size)
    fit_period, fit_start = np.polyfit(n, t_us, 1)
    assert fit_period == pytest.approx(period_us, rel=1e-5)  # the sample clock runs at the set rate, no drift
    # Each t_us is read in the sample interrupt, which may wait behind an encoder interrupt: a few microseconds.
    jitter = np.abs(t_us - (fit_start + fit_period * n))
    assert jitter.max() <= 25
    rest = t_us * 1e-6 - clock_offset_s(log, wheel_trial["run_at_s"]) < wheel_trial["moves_start_s"]
    at_rest = np.diff(t_us)[rest[1:]]
    # At rest each tick's t_us is within 1 us of the grid: the sample timer fires on its 4 us grid, and the tick reads
    # the clock 5 cycles sooner when the core happens to be awake (no wake-up from sleep, ATmega2560 datasheet 7.8.1).
    assert np.abs(at_rest - period_us).max() <= 1
    assert wheel_trial["stopped"]["overruns"] == 0 and log.report.dropped_records == 0
    assert not [e for e in log.events if e.kind == "error"]
    assert wheel_trial["stopped"]["samples"] == len(log["enc"]) == log.report.records["enc"]
    assert log.report.clean and log.report.end_reason == "stop"


@pytest.mark.emu
def test_imu_and_joint_values_are_what_the_parts_reported(wheel_trial):
    log = parse_log(wheel_trial["serial"])
    rig = wheel_trial["rig"]
    history = rig.sensor_history()
    offset = clock_offset_s(log, wheel_trial["run_at_s"])
    slice_s = rig.slice_cycles / F_CPU_HZ

    def candidates(t_read, columns):
        """Values the registers held from t_read to 3 ms after (when the reads of that tick are made)."""
        first = max(0, int(np.searchsorted(history["t_s"], t_read - slice_s, side="right")) - 1)
        last = int(np.searchsorted(history["t_s"], t_read + 3e-3, side="right"))
        return {tuple(int(history[c][i]) for c in columns) for i in range(first, last)}

    enc = log["enc"]
    t_enc = enc.raw["t_us"].astype(np.int64) * 1e-6 - offset
    for t, raw in zip(t_enc, enc.raw["joint_raw"]):
        assert (int(raw),) in candidates(t, ["joint_raw"]), f"joint {raw} at {t:.4f} s"
    phi_true = np.array([rig.sensor_inputs(t).phi_rad for t in t_enc])
    assert np.abs(enc.si["phi_rad"] - phi_true).max() < 2 * 2 * math.pi / 4096 + 5e-3 * 4.2  # quantum + motion

    for body in ("head", "tail"):
        imu = log[f"imu_{body}"]
        assert len(imu) == len(enc)  # imu_div 1: every tick
        t_imu = imu.raw["t_us"].astype(np.int64) * 1e-6 - offset
        for kind in ("accel", "gyro", "mag"):
            columns = [f"{body}_{kind}_{axis}" for axis in "xyz"]
            fields = [f"{kind}_{axis}_raw" for axis in "xyz"]
            values = np.stack([imu.raw[f] for f in fields], axis=1).astype(np.int64)
            # Per axis: a new sample may land between two axes of one read, as on the chip (its block data update
            # keeps each axis's two bytes together, not the three axes).
            for t, v in zip(t_imu, values):
                for column, value in zip(columns, v.tolist()):
                    assert (value,) in candidates(t, [column]), f"{column} {value} at {t:.4f} s"
            if kind != "mag":
                assert values.std(axis=0).min() > 0  # the values move: equality means something
        inputs = [getattr(rig.sensor_inputs(t), body) for t in t_imu]
        force = np.array([i.specific_force_m_s2 for i in inputs])
        rate = np.array([i.angular_rate_rad_s for i in inputs])
        si_force = np.stack([imu.si[f"accel_{a}_m_s2"] for a in "xyz"], axis=1)
        si_rate = np.stack([imu.si[f"gyro_{a}_rad_s"] for a in "xyz"], axis=1)
        assert np.abs(si_force - force).max() < 0.05 + 0.2  # the accelerometer's LSB at its range, and 5 ms of motion
        assert np.abs(si_rate - rate).max() < 0.01 + 0.15


@pytest.mark.emu
def test_card_mtools_parser_and_serial_download_agree(wheel_trial):
    serial, card = wheel_trial["serial"], wheel_trial["card"]
    assert serial == card  # byte for byte: a card reader and the serial download give the same file
    assert wheel_trial["download"].verified
    entry = wheel_trial["entry"]
    assert entry.complete and entry.size == len(card)
    log = parse_log(card)
    assert log.report.checksum_ok and log.report.file_crc32 == entry.crc32 == zlib.crc32(card[:-512])
    assert f"{entry.crc32:08x}" == str(wheel_trial["stopped"]["crc32"]).lower()
    assert wheel_trial["stopped"]["blocks"] * 512 == len(card)
    fsck_clean(wheel_trial["rig"].image_path)
    listing = mtools(["mdir", "-b", "::"], wheel_trial["rig"].image_path)
    assert wheel_trial["started"]["file"] in listing


@pytest.mark.emu
def test_power_cut_keeps_everything_but_the_last_block(logger_firmware, tmp_path):
    options = LoggerRigOptions(wheel_fl_rad_s=3.0, wheel_fr_rad_s=-2.0, wheel_r_rad_s=1.0)
    with LoggerRig(options) as rig:
        with connect_logger(rig) as session:
            client = session.client
            started, t0 = start_held(session, "CUT1", file_mb=1)
            run_at_s, cut_s = t0 + 0.05, t0 + 2.0
            rig.set_run(1, at_s=run_at_s)
            rig.schedule("power_cut", cut_s)
            rig.schedule("power_restore", cut_s + 0.5)
            rig.step_to(cut_s + 0.2)
            rig.flush_card()
            fsck_clean(rig.image_path)  # the card as pulled from a dead logger: a sound volume
            client.notices.clear()
            assert client.wait_boot(30.0)  # power back at cut_s + 0.5: it boots again
            assert rig.time_s > cut_s + 0.5
            client.identify()
            entry = client.entry(started["file"])
            assert not entry.complete
            result = client.download(started["file"], tmp_path)
        fsck_clean(rig.image_path)
        assert card_file(rig, started["file"], tmp_path) == (tmp_path / started["file"]).read_bytes()
        assert not result.verified and result.checksum == "no_trailer"
        log = parse_log((tmp_path / started["file"]).read_bytes())
        report = log.report
        assert report.checksum == "no_trailer" and not report.missing_blocks and not report.bad_blocks
        enc = log["enc"]
        offset = clock_offset_s(log, run_at_s)
        t_rig = enc.raw["t_us"].astype(np.int64) * 1e-6 - offset
        records_per_block = 478 // (20 + 24 + 24)
        block_s = records_per_block / 200
        assert t_rig[-1] <= cut_s and t_rig[-1] > cut_s - 2 * block_s - 0.01  # at most the block in RAM and the one
        logged = np.stack([enc.raw[f"wheel_{n}_counts"] for n in ("fl", "fr", "r")], axis=1).astype(np.int64)
        assert_counts_are_the_truth(rig, t_rig, logged)  # being programmed are lost


def _fault_trial(
    tmp_path, fault_options: dict, expected_fault: str, fault_after_s: float | None = 1.0, stop_after_s: float = 3.0
):
    """A trial with a fault: fault_options for the rig, the fault given as {"what": ...} applied fault_after_s after the
    log has started."""
    what = fault_options.pop("what", None)
    options = LoggerRigOptions(wheel_fl_rad_s=2.0, **fault_options)
    with LoggerRig(options) as rig, connect_logger(rig) as session:
        client = session.client
        started, t0 = start_held(session, "FAULT", file_mb=1)
        if what is not None:
            rig.schedule(what, t0 + fault_after_s)
        rig.step_to(t0 + stop_after_s)
        status = client.status()
        assert status["state"] == "FAULT" and status["fault"] == expected_fault
        notices = [n for n in client.notices if n.kind == "state"]
        assert any(n.fields.get("fault") == expected_fault for n in notices)  # the logger said so as it happened
        stopped = client.stop()
        assert client.status()["state"] == "IDLE"  # and stop clears it
        on_card = card_file(rig, started["file"], tmp_path)
        fsck_clean(rig.image_path)
        return stopped, parse_log(on_card), rig


@pytest.mark.emu
def test_card_removed_mid_trial_is_reported_and_what_was_written_is_intact(logger_firmware, tmp_path):
    _, log, _ = _fault_trial(tmp_path, {"what": "card_removed"}, "CARD_REMOVED")
    report = log.report
    assert report.checksum == "no_trailer" and not report.missing_blocks and not report.bad_blocks
    assert len(log["enc"]) > 100


@pytest.mark.emu
def test_write_error_mid_trial_is_reported_and_what_was_written_is_intact(logger_firmware, tmp_path):
    _, log, _ = _fault_trial(tmp_path, {"what": "write_error"}, "CARD_WRITE_ERROR")
    assert log.report.checksum in ("no_trailer", "ok") and not log.report.missing_blocks
    assert len(log["enc"]) > 100


@pytest.mark.emu
def test_card_full_mid_trial_is_reported_and_what_was_written_is_intact(logger_firmware, tmp_path):
    layout = card_layout(make_card_image(tmp_path / "probe.img", 64))
    limit = layout.cluster_block(3) + 40  # the first log starts at cluster 3 (the root folder is cluster 2)
    _, log, _ = _fault_trial(tmp_path, {"card_full": limit}, "CARD_WRITE_ERROR")
    assert not log.report.missing_blocks and log.report.verified_through_seq >= 30
    assert len(log["enc"]) > 100


@pytest.mark.emu
def test_a_log_that_does_not_fit_the_card_is_refused(logger_firmware):
    with LoggerRig(LoggerRigOptions(card_mb=64)) as rig, connect_logger(rig) as session:
        client = session.client
        client.set("file_mb", 100)
        with pytest.raises(LoggerError) as excinfo:
            client.start("BIG")
        assert excinfo.value.error == "CARD_FULL"
        assert client.status()["state"] == "IDLE" and client.ls() == []
    fsck_clean(rig.image_path)


@pytest.mark.emu
def test_a_full_file_ends_the_log_cleanly_with_its_trailer(logger_firmware, tmp_path):
    options = LoggerRigOptions(wheel_r_rad_s=-3.0)
    with LoggerRig(options) as rig, connect_logger(rig) as session:
        client = session.client
        for name, value in (("file_mb", 1), ("sample_hz", 1000), ("imu_div", 1)):
            client.set(name, value)
        started = client.start("FULL")
        client.wait_state({"FAULT"}, timeout_s=600)
        assert client.status()["fault"] == "FILE_FULL"
        client.stop()
        result = client.download(started["file"], tmp_path)
    log = parse_log((tmp_path / started["file"]).read_bytes())
    assert result.verified and log.report.end_reason == "card_full" and log.report.checksum_ok
    assert result.size == 1 << 20


@pytest.mark.emu
def test_multi_megabyte_download_over_a_noisy_link_is_identical_and_resumes(logger_firmware, tmp_path):
    tool = sample_logs.build(tmp_path)
    script = ["log_id 0x5eed2222", "board mega_logger", "fw 0.1.0", "build big", "rate_hz 1000", "imu_decimation 1"]
    rng = np.random.default_rng(5)
    for i in range(32_000):
        t = 1000 * i
        a = rng.integers(-32768, 32767, 9)
        script += [
            f"enc {t} {i} {-i} {3 * i} {i % 4096} 1",
            f"imu_head {t + 100} {' '.join(map(str, a))} 3",
            f"imu_tail {t + 300} {' '.join(map(str, a[::-1]))} 3",
        ]
    script.append("close 0")
    sample_logs.write(tool, "\n".join(script) + "\n", tmp_path / "big.bin")
    big = (tmp_path / "big.bin").read_bytes()
    assert len(big) > 2_000_000
    image = make_card_image(tmp_path / "card.img", 4096, {"LOG00001.BIN": big}, cluster_kib=32)  # a real 4 GB card
    options = LoggerRigOptions(serial_corrupt_rate=2e-5, serial_drop_rate=1e-5, serial_seed=4)
    out = tmp_path / "out"
    with LoggerRig(options, image=image) as rig, connect_logger(rig) as session:
        client = session.client
        part = out / "LOG00001.BIN.part"

        def pull_the_plug(done: int, total: int) -> None:  # the logger loses power once a third is through
            if done > total // 3 and rig.powered:
                rig.apply("power_cut")

        with pytest.raises(DownloadError, match="--resume"):
            client.download("LOG00001.BIN", out, progress=pull_the_plug)
        kept = part.read_bytes()
        assert big.startswith(kept) and len(kept) > len(big) // 3
        rig.apply("power_restore")
        client.notices.clear()
        assert client.wait_boot(30.0)
        client.identify()
        t0 = rig.time_s
        result = client.download("LOG00001.BIN", out, resume=True)
        emulated_s = rig.time_s - t0
        counts = dict(rig.faults.counts)
    assert (out / "LOG00001.BIN").read_bytes() == big
    assert result.verified and result.resumed_from == len(kept)
    assert counts["to_host_flipped"] + counts["to_host_dropped"] > 5 and result.retransmissions > 0
    fraction = (len(big) - len(kept)) / (emulated_s * 100_000)
    print(
        f"\nresumed download: {len(big) - len(kept)} bytes in {emulated_s:.2f} emulated s = {fraction:.0%} of the "
        f"line rate, {result.retransmissions} chunks re-sent, {result.timeouts} timeouts, link faults {counts}"
    )
    # The rate is in emulated time (the virtual clock), so it does not depend on the machine; the benchmark measures it.
    assert fraction > 0.5


@pytest.mark.emu
def test_names_that_are_paths_are_refused_on_both_sides(logger_firmware, tmp_path):
    with LoggerRig() as rig, connect_logger(rig) as session:
        client = session.client
        for bad in ("../LOG00001.BIN", "/etc/passwd", ".."):
            with pytest.raises(UnsafeNameError):
                client.download(bad, tmp_path)
        for line, message in (
            (b"read ../x 0 16", "'../x' is not a name (1..15 of A-Z a-z 0-9 . _ -)"),
            (b"read LOG00001.BIN 0", "usage: read FILE OFFSET LENGTH"),
        ):
            client.line.write_line(line)  # a plain request straight to the firmware
            reply = client.poll(2.0)
            while reply is not None and not (hasattr(reply, "ok") and reply.seq is None):
                reply = client.poll(2.0)
            assert reply is not None and not reply.ok and reply.error == "BAD_ARG"
            assert reply.message == message
        with pytest.raises(LoggerError) as excinfo:
            client.request("read", "..", 0, 16)
        assert excinfo.value.error in ("NO_FILE", "BAD_ARG")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.emu
def test_an_absent_imu_is_reported(logger_firmware):
    with LoggerRig(LoggerRigOptions(imu_absent="tail")) as rig, connect_logger(rig) as session:
        selftest = session.client.selftest()
        assert selftest["imu_tail"] == "absent" and selftest["imu_head"] == "ok" and selftest["card"] == "ok"
        assert session.client.status()["imu_tail"] == "absent"


@pytest.mark.emu
def test_cli_trial_and_download_on_a_kept_card(logger_firmware, tmp_path):
    card = tmp_path / "card.img"
    rig_set = ["--rig", "virtual", "--rig-set", f"card_image={card}", "--rig-set", "wheel_fl_rad_s=2"]
    run = subprocess.run(
        [LANDFISH, "logger", "start", "CLI1", "--seconds", "1.5", "--file-mb", "1", *rig_set, "--json"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stderr
    stopped = json.loads(run.stdout)["stop"]
    ls = subprocess.run([LANDFISH, "logger", "ls", *rig_set], capture_output=True, text=True, timeout=600)
    assert ls.returncode == 0 and stopped["file"] in ls.stdout and "complete" in ls.stdout
    got = subprocess.run(
        [LANDFISH, "logs", "download", "--all", "--out", str(tmp_path / "out"), *rig_set],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert got.returncode == 0, got.stderr
    assert "verified end to end" in got.stdout
    log = parse_log((tmp_path / "out" / stopped["file"]).read_bytes())
    assert log.report.clean and log.header.meta.get("trial_id") == "CLI1"
    assert shutil.which("fsck.fat") and fsck_clean(card)
    os.remove(card)
