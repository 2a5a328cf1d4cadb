"""Fitting loss coefficients: on a synthetic study made by the model itself, written as the firmware's own native logs
(12-bit joint, 4x wheel counts), driven by a measured-phi-like joint angle (overshoot, upward offset with flattened
troughs, a phase lag) and moving at the RUN edge, the fit with the measured phi recovers c1 and c2; it leaves out
and reports trials that failed, carry warnings or were not steady; the CLI's errors are one line."""

import dataclasses
import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hil_sim.errors import InputError
from hil_sim.model.fit import FitTrial, HeadSpeed, fit_losses, head_speed, identifiability, model_head_speed
from hil_sim.model.phi_input import SampledPhi, SinePhi, SmoothedPhi
from hil_sim.model.simulate import simulate
from hil_sim.params import load_params
from hil_sim.plant.body_wheels import encoder_counts, wheel_distances
from host.cli import main
from host.study import read_json, run_study, spec_dict, study_specs, write_json
from host.study_fit import fit_study, study_fit_trials

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tools.logfmt_tool import sample_logs  # noqa: E402

LANDFISH = str(Path(sys.executable).with_name("landfish"))
TRUTH = load_params().replace(c1=0.5, c2=0.15)  # the synthetic plant: neither the reference rig's 0.4 nor 0.2
DURATION_S, WINDOW_S = 24.0, (8.0, 22.0)
FREQS, AMPS = (1.0, 1.5, 2.0), (15.0, 20.0, 25.0, 35.0)
U0_M_S = 0.012  # the robot still rolls at the RUN edge (after the calibration sweep)
PRE_S = 0.4  # logged before the RUN edge
TICK_US = 5000
JOINT_ZERO_RAW = 2048


RIPPLE = ((7, 0.06), (13, 0.03))  # (harmonic, deg): the drive's tracking error, about the virtual rig's ripple


@dataclasses.dataclass(frozen=True)
class DrivenPhi:
    """What a drive does with a commanded sine: 3 % over, shifted up with flattened troughs, lagging 0.1 rad, with
    the tracking ripple that dithers the encoder's quantization; ramped in over 1 s (phi, phid, phidd analytic)."""

    amp_rad: float
    freq_hz: float

    @property
    def period_s(self) -> float:
        return 1.0 / self.freq_hz

    def evaluate(self, t):
        t = np.asarray(t, float)
        w = 2 * math.pi * self.freq_hz
        th = w * t - 0.1
        g = 1.03 * np.sin(th) + 0.05 * (1 - np.cos(2 * th))
        g1 = w * (1.03 * np.cos(th) + 0.1 * np.sin(2 * th))
        g2 = w * w * (-1.03 * np.sin(th) + 0.2 * np.cos(2 * th))
        s = np.clip(t, 0.0, 1.0)  # the quintic ramp of SinePhi over 1 s
        r, r1, r2 = s**3 * (10 - 15 * s + 6 * s**2), 30 * s**2 * (1 - s) ** 2, 60 * s * (1 - s) * (1 - 2 * s)
        a = self.amp_rad
        phi, phid, phidd = a * r * g, a * (r1 * g + r * g1), a * (r2 * g + 2 * r1 * g1 + r * g2)
        for k, amp_deg in RIPPLE:
            wr, ar = k * w, math.radians(amp_deg)
            phi, phid, phidd = phi + ar * np.sin(wr * t), phid + ar * wr * np.cos(wr * t), phidd - ar * wr**2 * np.sin(wr * t)
        return phi, phid, phidd


def _log_script(
    trial_id: str, freq: float, amp: float, duration_s: float = DURATION_S, glitch: bool = False
) -> tuple[str, float]:
    """A native log of the model (TRUTH) driven by DrivenPhi from U0_M_S (still rolling before the RUN edge), and
    the head's mean speed over the window. glitch: the joint reads 10 deg off in one sample a second (bad reads)."""
    traj = simulate(TRUTH, DrivenPhi(math.radians(amp), freq), duration_s, rate_hz=200.0, u0_m_s=U0_M_S)
    dist = wheel_distances(TRUTH, traj.t_s, traj.u_m_s, traj.theta_rad, traj.phi_rad, traj.x2_m, traj.y2_m)
    n_pre = round(PRE_S * 200)
    lines = [
        "log_id 0x00f17001",
        "board mega_logger",
        "fw 0.1.0",
        "build fit-test",
        "rtc 2026 12 22 15 0 0 1",
        "t0_us 1000",
        "rate_hz 200",
        "imu_decimation 2",
        f"cal joint_zero_raw {JOINT_ZERO_RAW}",
        f"cal wheel_counts_per_rev {TRUTH.wheel_counts_per_rev}",
        f"meta trial_id={trial_id}",
        f"meta amp_deg={amp:g}",
        f"meta freq_hz={freq:g}",
    ]
    before = -U0_M_S * (np.arange(n_pre, 0, -1) / 200.0)  # rolled at U0 up to the edge
    wheels = [np.concatenate([before, d]) for d in (dist.front_left_m, dist.front_right_m, dist.rear_m)]
    counts = [encoder_counts(TRUTH, w) for w in wheels]
    phi = np.concatenate([np.zeros(n_pre), traj.phi_rad])
    for i in range(phi.size):
        t_us = 1000 + TICK_US * i
        raw = (round(phi[i] / (2 * math.pi / 4096)) + JOINT_ZERO_RAW + (114 if glitch and i % 200 == 0 else 0)) % 4096
        lines.append(f"enc {t_us} {counts[0][i]} {counts[1][i]} {counts[2][i]} {raw} {int(i >= n_pre)}")
        if i == n_pre:
            lines.append(f"event {t_us} 1 0 1")
    lines.append("close 0")
    return "\n".join(lines) + "\n", float(np.mean(traj.u_m_s[traj.t_s >= 0.5 * duration_s]))


class LogRig:
    """A trial runner that writes each trial's native log and an ok trial.json; faults by trial id."""

    def __init__(self, tool: Path, fail=(), warn=(), unsteady=(), glitch=(), window_s=WINDOW_S):
        self.tool, self.fail, self.warn, self.unsteady = tool, set(fail), set(warn), set(unsteady)
        self.glitch, self.window_s = set(glitch), window_s

    def __call__(self, spec, folder: Path) -> dict:
        fields = spec_dict(spec)
        if spec.trial_id in self.fail:
            result = dict(fields, status="failed", reason="closing the log: no answer from the logger")
        else:
            script, v_ss = _log_script(spec.trial_id, spec.freq_hz, spec.amp_deg, spec.duration_s, spec.trial_id in self.glitch)
            sample_logs.write(self.tool, script, folder / "LOG00001.BIN")
            result = dict(
                fields,
                status="ok",
                reason=None,
                v_ss_m_s=v_ss,
                steady=spec.trial_id not in self.unsteady,
                steady_state={"reason": "halves differ by 6.0 % (limit 5 %)"},
                window_s=list(self.window_s),
                log="LOG00001.BIN",
                warnings=["the log is missing 12 records"] if spec.trial_id in self.warn else [],
            )
        write_json(folder / "trial.json", result)
        return result


@pytest.fixture(scope="module")
def study(tmp_path_factory) -> Path:
    """The synthetic 12-trial study, written once for the module: f2_a20 failed, f1.5_a20 warned (doubtful),
    f1_a20 unsteady."""
    assert shutil.which("g++") is not None, "g++ is not installed: run tools/setup_debian.sh"
    root = tmp_path_factory.mktemp("fit")
    tool = sample_logs.build(root)
    out = root / "study"
    run_study(
        study_specs(FREQS, AMPS, DURATION_S),
        out,
        LogRig(tool, fail={"f2_a20"}, warn={"f1.5_a20"}, unsteady={"f1_a20"}),
        rig={"rig": "virtual"},
        params=TRUTH,
        progress=False,
    )
    return out


def test_the_measured_phi_fit_recovers_c1_and_c2_and_says_what_it_left_out(study):
    fit = fit_study(study, load_params(), ("c1", "c2"))  # from the reference rig's 0.4 and 0.2
    assert fit.result.values["c1"] == pytest.approx(TRUTH.c1, rel=0.02)
    assert fit.result.values["c2"] == pytest.approx(TRUTH.c2, rel=0.02)
    assert len(fit.result.trials) == 9
    # the study judges the runner's warning a doubt (host/trial_status.py): f1.5_a20 is doubtful, not ok
    assert {(x.trial_id, x.rule) for x in fit.left_out} == {
        ("f2_a20", "status"),
        ("f1.5_a20", "status"),
        ("f1_a20", "not steady"),
    }
    reasons = {x.trial_id: x.reason for x in fit.left_out}
    assert "no answer from the logger" in reasons["f2_a20"]
    assert reasons["f1.5_a20"].startswith("doubtful: ") and "missing 12 records" in reasons["f1.5_a20"]
    assert "halves differ" in reasons["f1_a20"]
    assert fit.plant == {"mu_k": TRUTH.mu_k, "c1": TRUTH.c1, "c2": TRUTH.c2, "Cd1": TRUTH.Cd1, "Cd2": TRUTH.Cd2}
    assert fit.result.correlation[0, 1] < -0.99  # the mean speeds see c1 and c2 nearly as one
    trial = fit.result.trials[0]
    assert trial.u0_m_s == pytest.approx(U0_M_S, rel=0.02)  # the speed at the RUN edge, from the wheels before it
    assert math.degrees(trial.phi.rms_residual_rad) < 0.05  # the smoothed phi follows the quantized joint


def test_a_joint_reading_the_smoothed_phi_cannot_follow_leaves_its_trial_out(tmp_path):
    out = tmp_path / "study"
    run_study(
        study_specs((2.0,), (25.0,), 10.0),
        out,
        LogRig(sample_logs.build(tmp_path), glitch={"f2_a25"}, window_s=(3.0, 9.0)),
        progress=False,
    )
    trials, left = study_fit_trials(out, load_params())
    assert trials == [] and [(x.trial_id, x.rule) for x in left] == [("f2_a25", "phi")]
    assert "deg RMS" in left[0].reason and "stop contact" in left[0].reason
    with pytest.raises(InputError, match=r"no trial the fit can use \(f2_a25: phi\)"):
        fit_study(out, load_params(), ("c1",))


def test_the_commanded_sine_puts_the_drive_overshoot_into_the_losses(study):
    fit = fit_study(study, load_params(), ("c1", "c2"), phi_source="commanded")
    # The joint went 3 % past the command: the sine's model is slow, and the fit takes losses out to make up.
    total = fit.result.values["c1"] + fit.result.values["c2"]
    assert total < 0.95 * (TRUTH.c1 + TRUTH.c2)


def test_smoothed_phi_takes_the_quantization_out_of_the_model():
    phi = DrivenPhi(math.radians(25), 1.5)
    t = np.arange(0, 24.0, 0.005)
    q = 2 * math.pi / 4096
    samples = np.round(phi.evaluate(t)[0] / q) * q
    window = (8.0, 22.0)

    def speed(input_phi):
        trial = FitTrial("t", 1.5, 25.0, input_phi, 0.0, window, HeadSpeed(1.0, 0.0, 0.0, 21))
        return model_head_speed(TRUTH, trial).mean_m_s

    exact = speed(phi)
    assert speed(SmoothedPhi(t, samples, 1.5)) == pytest.approx(exact, rel=2e-4)
    assert speed(SampledPhi(t, samples, 1.5)) > exact * 1.0005  # through every step, the quantization is thrust


def test_head_speed_reads_the_mean_and_the_oscillation():
    t = np.arange(0, 10.0, 0.005)
    w = 2 * math.pi * 1.5
    s = 0.3 * t + 0.02 / (2 * w) * np.sin(2 * w * t) - 0.01 / (2 * w) * np.cos(2 * w * t) + 0.001 * np.sin(w * t)
    got = head_speed(t, s, 1.5, (2.0, 9.0))  # u = 0.3 + 0.02 cos 2wt + 0.01 sin 2wt + ...
    assert (got.mean_m_s, got.osc_cos_m_s, got.osc_sin_m_s) == pytest.approx((0.3, 0.02, 0.01), abs=1e-9)
    assert got.n_periods == 10
    with pytest.raises(InputError, match="shorter than one tail period"):
        head_speed(t, s, 1.5, (2.0, 2.5))


def test_the_speed_oscillation_separates_c1_from_c2_only_where_it_is_known_far_better_than_the_mean():
    # The finding of docs/study.md, on a corner grid: the mean speeds see c1 and c2 nearly as one; the speed's
    # oscillation within a period known as well as the mean tells them apart no better, known 100x better it does.
    trials = [
        FitTrial(
            f"f{f:g}_a{a:g}", f, a, SinePhi(math.radians(a), f, 0.0, 1.0), 0.0, WINDOW_S, HeadSpeed(1.0, 0.0, 0.0, int(14 * f))
        )
        for f in (1.0, 2.0)
        for a in (15.0, 35.0)
    ]
    found = identifiability(load_params(), trials, ("c1", "c2"), sigma_mean=1e-4, sigma_oscillation=1e-4)
    assert found.correlation_mean[0, 1] < -0.999 and found.correlation_with_oscillation[0, 1] < -0.999
    assert found.condition_mean > 100
    assert np.all(found.relative_std_with_oscillation > 0.9 * found.relative_std_mean)
    sharp = identifiability(load_params(), trials, ("c1", "c2"), sigma_mean=1e-4, sigma_oscillation=1e-6)
    assert np.all(sharp.relative_std_with_oscillation < 0.5 * sharp.relative_std_mean)


def test_fit_refuses_what_it_cannot_do():
    trial = FitTrial("t", 1.5, 25.0, SinePhi(math.radians(25), 1.5), 0.0, WINDOW_S, HeadSpeed(0.4, 0.0, 0.0, 21))
    params = load_params()
    with pytest.raises(InputError, match="distinct loss coefficients"):
        fit_losses(params, [trial], ("c1", "c1"))
    with pytest.raises(InputError, match="distinct loss coefficients"):
        fit_losses(params, [trial], ("m1",))
    with pytest.raises(InputError, match="cannot fit"):
        fit_losses(params, [trial], ("c1", "c2"))
    with pytest.raises(InputError, match="positive measured mean speed"):
        fit_losses(params, [dataclasses.replace(trial, measured=HeadSpeed(math.nan, 0.0, 0.0, 21))], ("c1",))


def test_landfish_fit_prints_the_plant_beside_the_fit_and_writes_params(study, tmp_path, capsys):
    out = tmp_path / "fitted.toml"
    argv = ["fit", str(study), "--set", "c1=0.4", "--set", "c2=0.2", "--write-params", str(out)]
    assert main(argv + ["--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["phi"] == "measured" and report["trials_used"] == 9 and len(report["left_out"]) == 3
    assert report["plant"]["c1"] == TRUTH.c1 and abs(report["plant_relative_error"]["c2"]) < 0.02
    assert set(report["std_errors"]) == {"c1", "c2"} and all(v > 0 for v in report["std_errors"].values())
    assert load_params(out).c1 == pytest.approx(report["fitted"]["c1"])
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "plant 0.5" in text and "9 trials used, 3 left out" in text and "correlation c1-c2" in text
    assert "left out f2_a20 (status): failed: closing the log" in text


def test_landfish_fit_errors_are_one_line(study, tmp_path):
    def run(*argv):
        result = subprocess.run([LANDFISH, "fit", *map(str, argv)], capture_output=True, text=True)
        return result.returncode, result.stderr.strip()

    code, err = run(tmp_path / "nowhere")
    assert code == 1 and err.count("\n") == 0 and "no study at" in err
    code, err = run(study, "--fit", "c1,k9")
    assert code == 1 and err.count("\n") == 0 and "distinct loss coefficients" in err
    code, err = run(study, "--phi", "guessed")
    assert code == 2 and "invalid choice" in err
    empty = tmp_path / "empty"
    run_study(
        study_specs((1.0,), (15.0,), DURATION_S),
        empty,
        lambda spec, folder: (
            write_json(folder / "trial.json", dict(spec_dict(spec), status="failed", reason="x"))
            or read_json(folder / "trial.json")
        ),
        progress=False,
    )
    code, err = run(empty)
    assert code == 1 and err.count("\n") == 0 and "no trial the fit can use (f1_a15: status)" in err
