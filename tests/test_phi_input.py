"""phi(t) inputs: the sine with its ramp, and sampled angles from a CSV."""

import math

import numpy as np
import pytest

from hil_sim.errors import InputError
from hil_sim.model.phi_input import SinePhi, read_phi_csv


def test_sine_without_ramp():
    phi = SinePhi(0.4, 2.0, 0.3)
    t = np.array([0.0, 0.1, 0.37])
    value, rate, accel = phi.evaluate(t)
    w = 2 * math.pi * 2.0
    assert np.allclose(value, 0.4 * np.sin(w * t + 0.3))
    assert np.allclose(rate, 0.4 * w * np.cos(w * t + 0.3))
    assert np.allclose(accel, -0.4 * w**2 * np.sin(w * t + 0.3))


def test_ramp_starts_at_rest_and_its_derivatives_are_consistent():
    phi = SinePhi(0.5, 1.5, 0.7, ramp_s=2.0)
    t = np.linspace(0, 4, 40001)
    value, rate, accel = phi.evaluate(t)
    assert value[0] == 0 and rate[0] == 0 and accel[0] == 0
    assert np.allclose(np.gradient(value, t)[1:-1], rate[1:-1], atol=1e-5)
    assert np.allclose(np.gradient(rate, t)[1:-1], accel[1:-1], atol=1e-3)
    after = t > 2.0
    assert np.allclose(value[after], 0.5 * np.sin(2 * math.pi * 1.5 * t[after] + 0.7))


def test_sampled_csv_reproduces_the_sine(tmp_path):
    t = np.linspace(0, 5, 1001)
    path = tmp_path / "phi.csv"
    path.write_text("t,phi\n" + "".join(f"{float(a)!r},{0.3 * math.sin(3 * a)!r}\n" for a in t))
    phi = read_phi_csv(path, freq_hz=3 / (2 * math.pi))
    value, rate, _ = phi.evaluate(np.array([1.234, 4.0]))
    assert np.allclose(value, 0.3 * np.sin(3 * np.array([1.234, 4.0])), atol=1e-8)
    assert np.allclose(rate, 0.9 * np.cos(3 * np.array([1.234, 4.0])), atol=1e-5)
    with pytest.raises(InputError, match="cover 0 to 5 s"):
        phi.evaluate(np.array([6.0]))


@pytest.mark.parametrize(
    "text, message",
    [
        ("time,angle\n0,0\n", "columns 't'"),
        ("t,phi\n0,a\n1,2\n", "must be a number"),
        ("t,phi\n0,0\n2,0\n1,0\n3,0\n4,0\n", "strictly increasing"),
        ("t,phi\n0,0\n1,0\n", "at least 4"),
    ],
)
def test_bad_csv_is_refused(tmp_path, text, message):
    path = tmp_path / "phi.csv"
    path.write_text(text)
    with pytest.raises(InputError, match=message):
        read_phi_csv(path)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"amp_rad": 2.0, "freq_hz": 1.0}, "below 90"),
        ({"amp_rad": 0.1, "freq_hz": 0.0}, "frequency"),
        ({"amp_rad": 0.1, "freq_hz": 1.0, "ramp_s": -1}, "ramp"),
    ],
)
def test_bad_sine_is_refused(kwargs, message):
    with pytest.raises(InputError, match=message):
        SinePhi(**kwargs)
