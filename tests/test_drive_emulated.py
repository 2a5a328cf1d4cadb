"""The real RedBoard ELF in the emulator, closed loop with the gearmotor and tail plant, driven through the host client."""

import json

import pytest
from cli_run import landfish

from hil_sim.rig.drive_rig import DriveRig
from host.board_session import open_drive
from host.drive_client import DriveError
from host.protocol import parse_line
from host.transport import RigLine

pytestmark = pytest.mark.emu


def test_calibration_with_asymmetric_stops_finds_their_centre():
    result = landfish(
        "drive",
        "calibrate",
        "--rig",
        "virtual",
        "--rig-set",
        "stop_pos_deg=41",
        "--rig-set",
        "stop_neg_deg=-37",
        "--rig-set",
        "start_phi_deg=-20",
        "--json",
    )
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["status"]["state"] == "READY"
    assert report["status"]["span_deg"] == pytest.approx(78.0, abs=0.5)
    truth = report["truth"]
    assert truth["stops_center_deg"] == 2.0
    assert abs(truth["phi_deg"] - 2.0) <= 0.5  # the tail really sits at the stops' middle
    assert abs(report["status"]["phi_deg"]) <= 0.5  # and the firmware calls that zero


@pytest.mark.parametrize(
    "rig_sets, fault",
    [
        (["encoder_disconnected=true"], "ENCODER_DISCONNECTED"),
        (["encoder_disconnected=true", "start_phi_deg=40"], "ENCODER_DISCONNECTED"),  # resting on the + stop
        (["motor_seized=true"], "MOTOR_SEIZED"),
        (["stop_pos_deg=175", "stop_neg_deg=-40"], "STOP_NOT_FOUND_POS"),
        (["stop_pos_deg=40", "stop_neg_deg=-175"], "STOP_NOT_FOUND_NEG"),
        (["stop_pos_deg=10", "stop_neg_deg=-10"], "SPAN_TOO_SMALL"),
    ],
)
def test_calibration_faults_have_their_own_code_and_leave_the_motor_off(rig_sets, fault):
    with open_drive(None, "virtual", rig_sets) as session:
        with pytest.raises(DriveError) as excinfo:
            session.client.calibrate(timeout_s=120)
        assert excinfo.value.error == fault
        status = session.client.status()
        assert status["state"] == "FAULT" and status["fault"] == fault and status["duty"] == 0
        session.rig.step_to(session.rig.time_s + 0.5)
        assert session.rig.truth()["current_a"] == pytest.approx(0.0, abs=1e-6)


def test_run_tracks_the_sine_within_one_degree_rms():
    result = landfish("drive", "run", "--rig", "virtual", "--freq", "1.5", "--amp-deg", "25", "--duration", "10", "--json")
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["steady_samples"] > 500
    assert report["tracking_rms_deg"] <= 1.0
    assert report["truth_tracking_rms_deg"] <= 1.0
    assert report["status"]["state"] == "READY"


def test_the_run_line_is_high_exactly_while_the_gait_runs():
    with open_drive(None, "virtual", []) as session:
        session.rig.chip.trace_pin("D", 4)  # RUN, to the logger
        session.client.calibrate(timeout_s=120)
        record = session.client.run(2.0, telemetry_hz=0)
        cycles, levels = session.rig.chip.read_trace()
    assert levels.tolist() == [1, 0]  # one rise at the start of the gait, one fall after its ramp-out
    rise_s, fall_s = cycles / 16e6
    # The rise comes when the drive takes `run` (the host's latency, in emulated time, comes before that), and the
    # fall after the run's end and the amplitude's ramp-out.
    assert record.start_ms / 1000 <= rise_s < record.end_ms / 1000
    assert fall_s >= record.end_ms / 1000


def test_refused_inputs_change_nothing():
    with open_drive(None, "virtual", []) as session:
        client = session.client
        with pytest.raises(DriveError) as excinfo:
            client.request("run")
        assert excinfo.value.error == "BAD_STATE"  # not calibrated
        client.calibrate()
        before = client.get()
        client.request("set", "amp_deg", 38)  # allowed by the table, but beyond the 80 deg span's half minus margin
        with pytest.raises(DriveError) as excinfo:
            client.request("run")
        assert excinfo.value.error == "OUT_OF_RANGE"
        client.request("set", "amp_deg", before["amp_deg"])
        client.request("set", "freq_hz", 2.4)  # above freq_max_hz = 2.0
        with pytest.raises(DriveError) as excinfo:
            client.request("run")
        assert excinfo.value.error == "OUT_OF_RANGE"
        client.request("set", "freq_hz", before["freq_hz"])
        # Garbage and an overlong line, sent raw: each gets its error, nothing changes.
        line = client.line
        for raw, error in (
            (b"\x01\x02garbage\xff", "BAD_CHAR"),
            (b"x" * 200, "TOO_LONG"),
            (b"set amp_deg 99", "OUT_OF_RANGE"),
            (b"fly", "UNKNOWN_COMMAND"),
            (b"$07 status*0000", "BAD_CRC"),
        ):
            line.write_line(raw)
            reply = None
            for _ in range(50):
                got = line.read_line(0.5)
                if got is None:
                    continue
                message = parse_line(got)
                if hasattr(message, "ok"):
                    reply = message
                    break
            assert reply is not None and not reply.ok and reply.error == error, raw
        assert client.get() == before
        assert client.status()["state"] == "READY"


def test_parameters_survive_a_reset_and_a_corrupt_eeprom_gives_defaults():
    with open_drive(None, "virtual", []) as session:
        session.client.set("freq_hz", 1.25)
        session.client.save()
        session.rig.stop()
        image = session.rig.chip.eeprom_read()

    def boot(eeprom):
        with DriveRig(eeprom=eeprom) as rig:
            line = RigLine(rig, rig.chip, "virtual drive", board="drive")  # on the rig's clock: boot, then ask
            lines = [line.read_line(0.5) for _ in range(2)]
            line.write_line(b"get freq_hz")
            for _ in range(10):
                reply = line.read_line(0.5)
                if reply and reply.startswith(b"ok get"):
                    return [x for x in lines if x], reply
        raise AssertionError("no reply")

    banner, reply = boot(image)
    assert reply == b"ok get freq_hz=1.25"
    assert not any(b"warn" in x for x in banner)
    corrupt = bytearray(image)
    corrupt[10] ^= 0x40
    banner, reply = boot(bytes(corrupt))
    assert reply == b"ok get freq_hz=1.5"
    warnings = [parse_line(x) for x in banner if b"warn" in x]
    assert len(warnings) == 1 and warnings[0].fields == {"params": "defaults", "reason": "bad_crc"}
