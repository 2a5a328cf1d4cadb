"""The tail drive plant: datasheet figures, driver modes, stops, friction asymmetry, encoder, both loads."""

import math
import time

import numpy as np
import pytest

from hil_sim.errors import InputError, ParameterError
from hil_sim.model.generated_rhs import torque_accel
from hil_sim.plant import TailDriveParams, TailDrivePlant, Vnh5019, encoder_edges, motor_constants
from hil_sim.plant.encoder import CHANNEL_A, CHANNEL_B, angle_counts
from hil_sim.plant.gearmotor import DEFAULT_COULOMB_NM, DEFAULT_VISCOUS_NMS, POLOLU_4753
from hil_sim.plant.tail_drive import drive_rhs

STALL_NM = 21 * 0.0980665
SPUR = 95 / 35  # tail turns per gearbox-output turn, inverted
RAD_S_TO_RPM = 60 / (2 * math.pi)
WIDE = {"stop_pos_deg": 170.0, "stop_neg_deg": -170.0, "joint_damping_nms": 0.0}


def run(plant, seconds, duty, ina, inb, en=True, dt=1e-3):
    """Step for a while at constant inputs; the list of outputs."""
    return [plant.step(dt, duty, ina, inb, en) for _ in range(round(seconds / dt))]


def bench(**overrides):
    return TailDrivePlant(TailDriveParams().with_overrides(overrides))


def test_datasheet_constants():
    m = motor_constants()
    assert m.resistance_ohm == pytest.approx(12 / 5.5)
    assert m.ke_v_s_rad == pytest.approx((12 - 0.2 * 12 / 5.5) / (200 * 50 / RAD_S_TO_RPM))
    assert m.kt_nm_a == pytest.approx(m.ke_v_s_rad, rel=0.005)  # eta = 0.68 makes Kt = Ke
    assert m.steady_output_torque_nm(12.0, 0.0, DEFAULT_COULOMB_NM, DEFAULT_VISCOUS_NMS) == pytest.approx(STALL_NM)
    no_load = POLOLU_4753.no_load_rpm / RAD_S_TO_RPM
    assert m.steady_output_torque_nm(12.0, no_load, DEFAULT_COULOMB_NM, DEFAULT_VISCOUS_NMS) == pytest.approx(0, abs=1e-9)


def test_no_load_speed_at_full_duty():
    plant = bench(start_phi_deg=-165.0, **WIDE)
    out = run(plant, 0.7, 1.0, True, False)[-1]
    rpm = out.phid_rad_s * SPUR * RAD_S_TO_RPM
    assert rpm == pytest.approx(200.0, rel=0.02)
    assert out.current_a == pytest.approx(0.2, rel=0.05)
    backward = run(bench(start_phi_deg=165.0, **WIDE), 0.7, 1.0, False, True)[-1]
    assert backward.phid_rad_s == pytest.approx(-out.phid_rad_s, rel=1e-6)


def test_stall_torque_against_a_stop():
    out = run(bench(), 1.0, 1.0, True, False)[-1]
    assert out.phid_rad_s == pytest.approx(0.0, abs=1e-6)
    assert out.joint_torque_nm / SPUR == pytest.approx(STALL_NM, rel=0.03)
    assert out.current_a == pytest.approx(5.5, rel=0.01)
    assert out.cs_v == pytest.approx(0.140 * 5.5, rel=0.01)


def test_brake_decelerates_faster_than_coast():
    def spun_up():
        plant = bench(start_phi_deg=-165.0, **WIDE)
        run(plant, 0.3, 1.0, True, False)
        return plant

    w0 = spun_up().step(1e-3, 1.0, True, False).phid_rad_s
    braked = run(spun_up(), 0.1, 0.0, True, True)  # brake to VCC: winding shorted
    coasted = run(spun_up(), 0.1, 0.0, False, False)  # brake to GND at duty 0: a coast
    assert abs(braked[-1].phid_rad_s) < 0.3 * w0
    assert braked[0].current_a < -3.0 and braked[-1].cs_v == 0.0
    assert 0.3 * w0 < coasted[-1].phid_rad_s < 0.97 * w0  # friction alone
    assert coasted[-1].current_a == 0.0
    assert run(spun_up(), 0.1, 0.0, True, False, en=False)[-1].phid_rad_s == pytest.approx(coasted[-1].phid_rad_s)


def test_driver_truth_table():
    drv, r, emf = Vnh5019(), 2.0, 3.0
    assert drv.current_a(0.5, True, False, 0.0, r) == pytest.approx(3.0)
    assert drv.current_a(0.5, False, True, 0.0, r) == pytest.approx(-3.0)
    assert drv.current_a(0.5, True, True, emf, r) == pytest.approx(-1.5)
    assert drv.current_a(0.5, False, False, emf, r) == pytest.approx(-0.75)
    assert drv.current_a(1.0, True, False, emf, r, en=False) == 0.0
    # Duty below the back-EMF: the low-side PWM cannot carry reverse current; a synchronous bridge can.
    assert drv.current_a(0.1, True, False, emf, r) == 0.0
    assert Vnh5019(ideal_bridge=True).current_a(0.1, True, False, emf, r) == pytest.approx(-0.9)
    assert drv.current_a(1.0, True, False, 13.0, r) == pytest.approx(-0.5)  # back-driven past full speed
    assert Vnh5019(current_limit_a=2.0).current_a(1.0, True, False, 0.0, r) == 2.0
    assert drv.cs_v(True, False, 5.0) == pytest.approx(0.7) and drv.cs_v(True, True, -5.0) == 0.0
    with pytest.raises(InputError):
        drv.current_a(1.2, True, False, 0.0, r)


@pytest.mark.parametrize("direction", [1, -1])
def test_tail_rests_at_configured_stops(direction):
    plant = bench(stop_pos_deg=41.0, stop_neg_deg=-37.0)
    stop = 41.0 if direction > 0 else -37.0
    outs = run(plant, 1.0, 1.0, direction > 0, direction < 0)
    phis = np.degrees([o.phi_rad for o in outs])
    assert np.max(direction * (phis - stop)) < 0.5
    assert phis[-1] == pytest.approx(stop, abs=0.05)
    assert abs(outs[-1].phid_rad_s) < 1e-6
    rest = run(plant, 0.5, 0.0, True, True)
    assert math.degrees(rest[-1].phi_rad) == pytest.approx(stop, abs=0.5) and abs(rest[-1].phid_rad_s) < 1e-3


def test_friction_asymmetry_changes_speed_by_direction():
    def speed(asymmetry, forward):
        plant = bench(friction_asymmetry=asymmetry, start_phi_deg=-165.0 if forward else 165.0, **WIDE)
        return abs(run(plant, 0.4, 0.2, forward, not forward)[-1].phid_rad_s)

    assert speed(0.0, True) == pytest.approx(speed(0.0, False), rel=1e-9)
    fwd, back = speed(0.5, True), speed(0.5, False)
    assert back > 1.08 * fwd  # more Coulomb friction turning forward


def test_counts_per_tail_revolution():
    plant = TailDrivePlant()
    assert plant.counts_per_tail_rev == pytest.approx(64 * 50 * 95 / 35)
    assert angle_counts(7 * 2 * math.pi * plant.total_ratio, 64) == 60800  # 7 tail turns, exactly
    assert angle_counts(-7 * 2 * math.pi * plant.total_ratio, 64) == -60800


def test_counts_and_edges_follow_the_tail_both_ways():
    plant = bench(start_phi_deg=-30.0)
    a, b, count = *plant.encoder_levels, plant.motor_counts
    for duty, ina, inb in ((0.6, True, False), (0.6, False, True)):
        for out in run(plant, 0.25, duty, ina, inb):
            assert out.motor_counts == angle_counts(out.motor_angle_rad, 64)
            assert len(out.edges) == abs(out.motor_counts - count)
            assert all(0.0 <= e.t_frac <= 1.0 for e in out.edges)
            assert [e.t_frac for e in out.edges] == sorted(e.t_frac for e in out.edges)
            for e in out.edges:
                a, b = (e.level, b) if e.channel == CHANNEL_A else (a, e.level)
            assert (a, b) == (out.encoder_a, out.encoder_b)
            count = out.motor_counts
    assert count == angle_counts(plant.total_ratio * plant.phi_rad, 64)


def test_edge_listing_order_reverses_with_direction():
    d = 2 * math.pi / 64
    forward = encoder_edges(0.0, 4 * d)
    assert [(e.channel, e.level) for e in forward] == [(CHANNEL_A, 1), (CHANNEL_B, 1), (CHANNEL_A, 0), (CHANNEL_B, 0)]
    assert [e.t_frac for e in forward] == pytest.approx([0.125, 0.375, 0.625, 0.875])
    backward = encoder_edges(0.0, -4 * d)
    assert [(e.channel, e.level) for e in backward] == [(CHANNEL_B, 1), (CHANNEL_A, 1), (CHANNEL_B, 0), (CHANNEL_A, 0)]
    rng = np.random.default_rng(1)
    for a0, a1 in rng.uniform(-50, 50, size=(200, 2)):
        assert len(encoder_edges(a0, a1)) == abs(angle_counts(a1, 64) - angle_counts(a0, 64))
    assert encoder_edges(0.1, 0.1) == []


def test_disconnected_encoder_gives_no_edges():
    plant = bench(encoder_disconnected=True)
    outs = run(plant, 0.2, 1.0, True, False)
    assert all(o.edges == () and (o.encoder_a, o.encoder_b) == (1, 1) for o in outs)
    assert outs[-1].motor_counts > 100  # the shaft still turns: counts are truth


def test_seized_motor_holds_the_tail():
    outs = run(bench(motor_seized=True, start_phi_deg=10.0), 0.1, 1.0, True, False)
    assert outs[-1].phi_rad == math.radians(10.0) and all(o.edges == () for o in outs)
    assert outs[-1].current_a == pytest.approx(5.5)


def flight_energies(plant, steps):
    """Kinetic energy per step, split into runs of steps with no stop contact."""
    runs, run_ = [], []
    for _ in range(steps):
        out = plant.step(1e-3, 0.0, False, False, en=False)  # driver outputs high-impedance
        if out.stop_torque_nm == 0.0:
            run_.append(plant.kinetic_energy_j())
        elif run_:
            runs, run_ = runs + [np.array(run_)], []
    return runs + [np.array(run_)] if run_ else runs


@pytest.mark.parametrize("damping_ratio", [0.0, 0.5])
def test_bench_energy_is_conserved_without_supply_and_friction(damping_ratio):
    plant = bench(
        supply_v=0.0,
        coulomb_nm=0.0,
        viscous_nms=0.0,
        joint_damping_nms=0.0,
        start_phi_deg=-35.0,
        stop_damping_ratio=damping_ratio,
    )
    plant._state[5] = 3.0  # a tail swinging at 3 rad/s
    e0 = 0.5 * (plant.tail_inertia_kgm2 + plant.reflected_inertia_kgm2) * 9.0
    runs = flight_energies(plant, 1000)
    assert len(runs) >= 2
    for energies in runs:  # between the stops: conserved
        assert np.max(np.abs(energies / energies[0] - 1)) < 1e-9
    starts = np.array([r[0] for r in runs]) / e0
    if damping_ratio == 0.0:  # elastic penalty contact: the RK4 error at the contact's kink is small
        assert np.max(np.abs(starts - 1)) < 1e-3
    else:  # restitution about 0.3: a bounce keeps about 9 % of the energy
        assert starts[0] == pytest.approx(1.0) and 0.05 < starts[1] < 0.15


def test_landfish_energy_is_conserved_when_lossless(lossless):
    params = TailDriveParams(load="landfish", coulomb_nm=0.0, viscous_nms=0.0, joint_damping_nms=0.0, stop_damping_ratio=0.0)
    plant = TailDrivePlant(params, lossless)
    plant._state[5] = 2.0
    e0 = plant.kinetic_energy_j()
    runs = flight_energies(plant, 800)
    assert len(runs) >= 2
    assert np.max(np.abs(runs[0] / e0 - 1)) < 1e-9
    assert np.max(np.abs(np.concatenate(runs) / e0 - 1)) < 1e-3


def test_landfish_coupling_matches_form_b(params):
    plant = TailDrivePlant(TailDriveParams(load="landfish"), params)
    state = np.array([0.1, 0.2, 0.3, 0.25, 0.4, -1.5])
    d = drive_rhs(state, 1, 1, 0.7, plant._c, plant._p)
    tau = d[7] + d[8] - plant.params.joint_damping_nms * state[5]  # gear + stop - joint damping
    udot, phidd = torque_accel(state[2], state[3], state[4], state[5], tau, plant._p)
    assert (d[3], d[5]) == pytest.approx((udot, phidd), rel=1e-12)


def test_landfish_swims_forward_and_rests_at_zero_duty():
    still = TailDrivePlant(TailDriveParams(load="landfish"))
    out = run(still, 0.5, 0.0, True, False)[-1]
    assert (out.body, out.phi_rad, out.current_a) == ((0.0, 0.0, 0.0, 0.0), 0.0, 0.0)
    plant = TailDrivePlant(TailDriveParams(load="landfish"))
    for k in range(4000):
        effort = 0.5 * math.cos(2 * math.pi * 1.5 * k * 1e-3)
        out = plant.step(1e-3, abs(effort), effort >= 0, effort < 0)
    assert out.body.x_m > 0.05 and abs(out.body.y_m) < out.body.x_m
    assert math.radians(-40) < out.phi_rad < math.radians(40)


def test_deterministic():
    def trace():
        plant = bench()
        return [(o.phi_rad, o.motor_counts, o.edges) for o in (plant.step(3e-4, 0.8, k % 7 < 4, k % 7 >= 4) for k in range(300))]

    assert trace() == trace()


def test_overrides_are_validated():
    p = TailDriveParams().with_overrides({"stop_pos_deg": 41, "stop_neg_deg": -37.0, "motor_seized": True})
    assert (p.stop_pos_deg, p.stop_neg_deg, p.motor_seized) == (41.0, -37.0, True)
    bad = [
        {"stop_pos": 41.0},
        {"stop_pos_deg": -38.0, "stop_neg_deg": -37.0},
        {"stop_pos_deg": 10.0, "stop_neg_deg": 10.0},
        {"load": "water"},
        {"coulomb_nm": -1e-3},
        {"friction_asymmetry": 1.0},
        {"supply_v": float("nan")},
        {"encoder_disconnected": "yes"},
        {"start_phi_deg": 50.0},
        {"gearbox_efficiency": 0.0},
        {"load": "landfish", "stop_pos_deg": 120.0},
    ]
    for values in bad:
        with pytest.raises(ParameterError):
            TailDriveParams().with_overrides(values)
    with pytest.raises(ParameterError, match="unknown"):
        TailDriveParams().with_overrides({"stop_pos": 41.0})
    with pytest.raises(InputError):
        TailDrivePlant().step(0.0, 0.5, True, False)


@pytest.mark.parametrize("load", ["bench", "landfish"])
def test_step_cost(load):
    plant = TailDrivePlant(TailDriveParams(load=load, stop_pos_deg=60, stop_neg_deg=-60))
    plant.step(1e-3, 0.5, True, False)
    n = 2000
    start = time.perf_counter()
    for k in range(n):
        plant.step(1e-3, 0.6, (k // 300) % 2 == 0, (k // 300) % 2 == 1)
    per_step_us = (time.perf_counter() - start) / n * 1e6
    print(f"\n{load}: {per_step_us:.1f} us per 1 ms step")
    assert per_step_us < 200.0
