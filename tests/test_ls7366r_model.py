"""The LS7366R counter model (hil_sim/emu/ls7366r.c) driven byte by byte, as the datasheet describes the chip."""

from __future__ import annotations

import numpy as np
import pytest

from hil_sim.emu import EmulatorError
from hil_sim.emu.ls7366r_model import CLR, CNTR, DTR, LOAD, MDR0, MDR1, OTR, RD, STR, WR, Ls7366rModel
from hil_sim.plant.encoder import count_levels

STR_CY, STR_BW, STR_IDX, STR_CEN, STR_PLS, STR_UD, STR_S = 0x80, 0x40, 0x10, 0x08, 0x04, 0x02, 0x01


@pytest.fixture
def counter():
    q = Ls7366rModel()
    yield q
    q.close()


def setup(q, mdr0=0x33, mdr1=0x02):
    q.transaction(bytes([WR | MDR0, mdr0]), 0)
    q.transaction(bytes([WR | MDR1, mdr1]), 0)
    q.transaction(bytes([CLR | CNTR]), 0)
    q.transaction(bytes([CLR | STR]), 0)


def quadrature(counts: np.ndarray, start_cycle: int = 100):
    """Edges (cycles, channels, levels) that walk an encoder through counts, one count per cycle."""
    levels_ab = [count_levels(int(k)) for k in counts]
    a, b = [ab[0] for ab in levels_ab], [ab[1] for ab in levels_ab]
    cycles, channels, levels = [], [], []
    for k in range(1, len(counts)):
        for ch, now, before in ((0, a[k], a[k - 1]), (1, b[k], b[k - 1])):
            if now != before:
                cycles.append(start_cycle + k)
                channels.append(ch)
                levels.append(now)
    return np.array(cycles), np.array(channels), np.array(levels)


def walk(q, counts, start_cycle=100):
    q.set_inputs(*count_levels(int(counts[0])))
    q.push_edges(*quadrature(np.asarray(counts), start_cycle))


def test_power_up_state_and_mode_registers_read_back(counter):
    assert counter.registers(0) == (0, 0, 0, 0, STR_PLS | STR_CEN)
    setup(counter)
    assert counter.transaction(bytes([RD | MDR0, 0]), 1)[1] == 0x33
    assert counter.transaction(bytes([RD | MDR1, 0]), 1)[1] == 0x02
    assert counter.registers(1).str == STR_CEN  # CLR STR cleared the power-loss latch


def test_x4_counts_follow_the_encoder_both_ways(counter):
    setup(counter, mdr1=0x00)  # 4-byte counter
    path = np.concatenate([np.arange(0, 500), np.arange(500, -300, -1)])
    walk(counter, path)
    assert counter.registers(100 + 499).cntr == 499
    assert counter.registers(100 + len(path)).cntr == (-299) & 0xFFFFFFFF  # two's complement below zero
    assert counter.registers(10_000).str & STR_BW  # it passed zero going down
    assert counter.counts["illegal"] == 0


@pytest.mark.parametrize("mode, divisor", [(0x31, 4), (0x32, 2), (0x33, 1)])
def test_x1_x2_x4_divide_and_do_not_drift_when_dithering(counter, mode, divisor):
    setup(counter, mdr0=mode, mdr1=0x00)
    dither = [1, 0] * 50 + [-1, 0] * 50  # an encoder shaking around one edge, ending where it began
    path = np.concatenate([np.arange(0, 400), 399 + np.array(dither)])
    walk(counter, path)
    assert counter.registers(10_000).cntr == 399 // divisor


def test_index_latches_cntr_into_otr_on_its_falling_edge_only(counter):
    setup(counter)
    walk(counter, np.arange(0, 1000))
    counter.index(0, 100 + 300)  # asserted (active low) at count 300
    counter.index(1, 100 + 600)  # released: no latch
    regs = counter.registers(100 + 999)
    assert regs.otr == 300 and regs.cntr == 999 and regs.str & STR_IDX
    assert counter.transaction(bytes([RD | OTR, 0, 0]), 2000) == b"\xff\x01\x2c"  # 300, MSB first
    assert counter.counts["index_pulses"] == 1


def test_two_byte_counter_wraps_with_carry_and_rd_cntr_loads_otr(counter):
    setup(counter)
    walk(counter, np.arange(0, 70_000))
    assert counter.registers(100 + 69_999).cntr == 69_999 - 65_536
    assert counter.registers(100 + 69_999).str & STR_CY
    assert counter.transaction(bytes([RD | CNTR, 0, 0]), 200_000)[1:] == (69_999 - 65_536).to_bytes(2, "big")
    assert counter.registers(200_000).otr == 69_999 - 65_536


def test_dtr_load_and_index_modes(counter):
    setup(counter, mdr0=0x13, mdr1=0x00)  # x4, INDEX/ loads CNTR from DTR
    counter.transaction(bytes([WR | DTR, 0x00, 0x01, 0x00, 0x00]), 0)
    counter.index(0, 5)
    assert counter.registers(5).cntr == 65_536
    counter.transaction(bytes([CLR | CNTR]), 6)
    counter.transaction(bytes([LOAD | CNTR]), 7)
    assert counter.registers(7).cntr == 65_536
    counter.transaction(bytes([WR | MDR0, 0x23]), 8)  # INDEX/ resets CNTR
    counter.index(1, 9)
    counter.index(0, 10)
    assert counter.registers(10).cntr == 0


def test_both_inputs_at_once_are_illegal_and_not_counted(counter):
    setup(counter)
    counter.set_inputs(0, 0)
    counter.push_edges([10, 10], [0, 1], [1, 1])  # A and B rise together: no direction
    assert counter.registers(20).cntr == 0 and counter.counts["illegal"] == 1


def test_deselected_bytes_and_late_edges(counter):
    setup(counter)
    assert counter.exchange(RD | MDR0, 0) == 0xFF  # not selected: MISO stays high
    counter.push_edges([50], [0], [1])
    with pytest.raises(EmulatorError, match="time order"):
        counter.push_edges([40], [0], [0])
