"""The parameter file, its overrides and its error messages."""

import pytest

from hil_sim.errors import ParameterError
from hil_sim.params import MODEL_PARAM_ORDER, PARAM_SPECS, load_params


def test_defaults_are_the_prototype_values(params):
    assert (params.m1, params.m2, params.l1, params.l2) == (2.542, 1.271, 0.19667, 0.09833)
    assert (params.I1, params.I2, params.g) == (0.033079, 0.0042496, 9.81)
    assert (params.Cd1, params.Cd2, params.mu_k, params.eps_v) == (0.0042, 0.0, 0.0, 0.001)
    assert (params.c1, params.c2, params.k1) == (0.4, 0.2, 0.0)
    assert (params.wheel_diameter, params.wheel_counts_per_rev, params.track_width) == (0.070, 20480, 0.080)
    assert params.gear_ratio == pytest.approx(95 / 35)


def test_defaults_follow_from_the_paper_body():
    # 3.813 kg and 0.59 m split at 2/3 from the nose; COMs mid-body; uniform 0.038 m wide boxes.
    p = load_params()
    head, tail, width = 0.59 * 2 / 3, 0.59 / 3, 0.038
    assert p.m1 + p.m2 == pytest.approx(3.813)
    assert p.l1 == pytest.approx(head / 2, abs=1e-5) and p.l2 == pytest.approx(tail / 2, abs=1e-5)
    assert p.I1 == pytest.approx(p.m1 * (head**2 + width**2) / 12, rel=1e-4)
    assert p.I2 == pytest.approx(p.m2 * (tail**2 + width**2) / 12, rel=1e-4)


def test_file_and_set_overrides_apply_in_order(tmp_path):
    f = tmp_path / "rig.toml"
    f.write_text("c1 = 0.9\nmu_k = 0.02\n")
    p = load_params(f, ["c1=1.5"])
    assert (p.c1, p.mu_k, p.m1) == (1.5, 0.02, 2.542)
    assert p.model_vector()[MODEL_PARAM_ORDER.index("c1")] == 1.5


@pytest.mark.parametrize(
    "override, message",
    [
        ("mass=3", "unknown parameter 'mass'"),
        ("m1=-1", "'m1' in --set must be > 0 kg"),
        ("c1=abc", "'abc' is not a number"),
        ("c1", "NAME=VALUE"),
        ("wheel_counts_per_rev=10.5", "positive whole number"),
        ("mu_k=-0.1", "must be >= 0"),
        ("g=inf", "finite"),
    ],
)
def test_bad_overrides_are_refused_with_a_clear_message(override, message):
    with pytest.raises(ParameterError, match=message.replace("(", r"\(")):
        load_params(overrides=[override])


def test_bad_files_are_refused(tmp_path):
    with pytest.raises(ParameterError, match="not found"):
        load_params(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("m1 = = 2\n")
    with pytest.raises(ParameterError, match="not valid TOML"):
        load_params(bad)
    text = tmp_path / "text.toml"
    text.write_text('m1 = "heavy"\n')
    with pytest.raises(ParameterError, match="must be a number"):
        load_params(text)


def test_every_spec_has_a_default():
    assert set(load_params().as_dict()) == set(PARAM_SPECS)
