"""SD card model (hil_sim/emu/sd_card.c) in SPI mode, driven by a small host that talks like a firmware driver."""

import os
import random

import pytest

from hil_sim.emu.sd_card_model import (
    BLOCK_BYTES,
    FAULT_FULL,
    FAULT_NONE,
    FAULT_REMOVED,
    FAULT_WRITE_ERROR,
    KIND_SDHC,
    KIND_SDSC,
    SdCardError,
    SdCardModel,
    create_image,
)

IMAGE_BYTES = 1 << 20  # 2048 blocks: C_SIZE 1 in a CSD 2.0
CYCLES_PER_BYTE = 29  # one SPI byte at fosc/2 with the polling loop, as measured in the emulator


def crc7(data: bytes) -> int:
    crc = 0
    for byte in data:
        for bit in range(7, -1, -1):
            top = (crc >> 6) & 1
            crc = (crc << 1) & 0x7F
            if ((byte >> bit) & 1) ^ top:
                crc ^= 0x09
    return crc


def crc16(data: bytes) -> int:
    crc = 0
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else crc << 1
            crc &= 0xFFFF
    return crc


def bits(reg: bytes, msb: int, width: int) -> int:
    """Bits [msb, msb - width + 1] of a big-endian register."""
    value = int.from_bytes(reg, "big")
    return (value >> (msb - width + 1)) & ((1 << width) - 1)


class SpiHost:
    """The master side: one byte each way per call, cycles advancing like an AVR clocking SPI."""

    def __init__(self, card: SdCardModel, cycles_per_byte: int = CYCLES_PER_BYTE):
        self.card = card
        self.cpb = cycles_per_byte
        self.cycle = 0

    def xfer(self, mosi: int = 0xFF) -> int:
        miso = self.card.exchange(mosi, self.cycle)
        self.cycle += self.cpb
        return miso

    def xfer_many(self, data: bytes) -> bytes:
        return bytes(self.xfer(b) for b in data)

    def read_n(self, n: int) -> bytes:
        return bytes(self.xfer() for _ in range(n))

    def select(self) -> None:
        self.card.select(True, self.cycle)

    def deselect(self) -> None:
        self.card.select(False, self.cycle)

    def power_up_clocks(self, n: int = 10) -> None:
        self.deselect()
        for _ in range(n):
            self.xfer()

    def frame(self, cmd: int, arg: int = 0, crc: int | None = None) -> bytes:
        body = bytes([0x40 | cmd]) + arg.to_bytes(4, "big")
        if crc is None:
            crc = crc7(body) << 1 | 1
        return body + bytes([crc])

    def command(self, cmd: int, arg: int = 0, crc: int | None = None, stuff: bool = False) -> int:
        """Send a command and return R1 (0xFF when no answer came within 10 bytes)."""
        self.xfer_many(self.frame(cmd, arg, crc))
        if stuff:
            self.xfer()
        for _ in range(10):
            r1 = self.xfer()
            if not r1 & 0x80:
                return r1
        return 0xFF

    def acmd(self, cmd: int, arg: int = 0) -> int:
        self.command(55)
        return self.command(cmd, arg)

    def wait_not_busy(self, limit: int = 100_000) -> tuple[int, int]:
        """Poll until MISO is 0xFF; the number of busy (0x00) bytes seen and the cycle of the first ready byte."""
        busy = 0
        for _ in range(limit):
            cycle = self.cycle
            if self.xfer() == 0xFF:
                return busy, cycle
            busy += 1
        raise AssertionError("card stayed busy")

    def wait_token(self, limit: int = 10_000) -> int:
        for _ in range(limit):
            b = self.xfer()
            if b != 0xFF:
                return b
        return 0xFF

    def init(self, hcs: bool = True) -> int:
        """The usual SPI init: clocks, CMD0, CMD8, ACMD41 until ready, CMD58; returns the OCR."""
        self.power_up_clocks()
        self.select()
        assert self.command(0, crc=0x95) == 0x01
        assert self.command(8, 0x1AA, crc=0x87) == 0x01
        self.read_n(4)
        for _ in range(50):
            if self.acmd(41, 0x40000000 if hcs else 0) == 0x00:
                break
        else:
            raise AssertionError("ACMD41 never finished")
        assert self.command(58) == 0x00
        return int.from_bytes(self.read_n(4), "big")

    def read_data_block(self, n: int = BLOCK_BYTES) -> tuple[int, bytes, int]:
        token = self.wait_token()
        if token != 0xFE:
            return token, b"", 0
        data = self.read_n(n)
        return token, data, int.from_bytes(self.read_n(2), "big")

    def read_block(self, block: int) -> bytes:
        assert self.command(17, block) == 0x00
        token, data, crc = self.read_data_block()
        assert token == 0xFE
        assert crc == crc16(data)
        return data

    def send_data(self, token: int, data: bytes, crc: int | None = None) -> int:
        """Send a token, a block and its CRC; return the data response (low 5 bits)."""
        self.xfer(token)
        self.xfer_many(data)
        self.xfer_many((crc16(data) if crc is None else crc).to_bytes(2, "big"))
        return self.xfer() & 0x1F

    def write_block(self, block: int, data: bytes) -> int:
        assert self.command(24, block) == 0x00
        response = self.send_data(0xFE, data)
        self.wait_not_busy()
        return response

    def register(self, cmd: int, n: int = 16) -> bytes:
        assert self.command(cmd) == 0x00
        token, data, crc = self.read_data_block(n)
        assert token == 0xFE and crc == crc16(data)
        return data


@pytest.fixture
def image(tmp_path):
    rng = random.Random(1234)
    path = tmp_path / "card.img"
    path.write_bytes(rng.randbytes(IMAGE_BYTES))
    return path


@pytest.fixture
def card(image):
    with SdCardModel(image) as c:
        yield c


@pytest.fixture
def host(card):
    return SpiHost(card)


def file_block(path, block: int) -> bytes:
    with open(path, "rb") as f:
        f.seek(block * BLOCK_BYTES)
        return f.read(BLOCK_BYTES)


def pattern(seed: int) -> bytes:
    return random.Random(seed).randbytes(BLOCK_BYTES)


# ---- init, registers --------------------------------------------------------------------------------------------------


def test_command_crcs_match_the_spec_constants():
    assert crc7(bytes([0x40, 0, 0, 0, 0])) << 1 | 1 == 0x95
    assert crc7(bytes([0x48, 0, 0, 0x01, 0xAA])) << 1 | 1 == 0x87


def test_init_sequence_ocr_and_csd_capacity(host, card):
    host.power_up_clocks()
    host.select()
    assert host.command(0, crc=0x95) == 0x01
    assert host.command(8, 0x1AA, crc=0x87) == 0x01
    assert host.read_n(4) == bytes([0x00, 0x00, 0x01, 0xAA])
    assert host.command(58) == 0x01
    assert int.from_bytes(host.read_n(4), "big") == 0x00FF8000  # not ready: no power-up or CCS bit yet
    answers = [host.acmd(41, 0x40000000) for _ in range(3)]
    assert answers == [0x01, 0x01, 0x00]  # default: two polls answered idle
    assert host.command(58) == 0x00
    assert int.from_bytes(host.read_n(4), "big") == 0xC0FF8000  # ready, CCS (SDHC)
    csd = host.register(9)
    assert bits(csd, 127, 2) == 1  # CSD 2.0
    assert bits(csd, 83, 4) == 9  # READ_BL_LEN 512
    c_size = bits(csd, 69, 22)
    assert (c_size + 1) * 512 * 1024 == IMAGE_BYTES
    assert csd[15] == crc7(csd[:15]) << 1 | 1
    cid = host.register(10)
    assert cid[15] == crc7(cid[:15]) << 1 | 1
    assert card.capacity_blocks == IMAGE_BYTES // BLOCK_BYTES
    assert host.command(13) == 0x00 and host.xfer() == 0x00  # R2: no errors
    assert host.acmd(51) == 0x00
    token, scr, crc = host.read_data_block(8)
    assert token == 0xFE and crc == crc16(scr) and scr[0] == 0x02
    assert card.commands == 15  # CMD55 and its ACMD count as two


def test_cmd0_needs_power_up_clocks_and_a_valid_crc(host):
    host.power_up_clocks(9)  # 72 clocks: not enough
    host.select()
    assert host.command(0, crc=0x95) == 0xFF
    host.power_up_clocks(1)
    host.select()
    assert host.command(0, crc=0x01) == 0xFF  # bad CRC in SD mode: no answer
    assert host.command(17, 0) == 0xFF  # anything else in SD mode: no answer
    assert host.command(0, crc=0x95) == 0x01


def test_power_up_bytes_are_configurable(card, host):
    card.set_power_up_bytes(0)
    host.select()
    assert host.command(0, crc=0x95) == 0x01


def test_cmd8_crc_is_checked_and_others_are_not(host):
    host.power_up_clocks()
    host.select()
    assert host.command(0, crc=0x95) == 0x01
    assert host.command(8, 0x1AA, crc=0x01) == 0x09  # idle + CRC error
    assert host.command(58, crc=0x01) == 0x01  # CRC off: ignored
    host.read_n(4)


def test_ncr_delay_is_configurable(card, host):
    host.power_up_clocks()
    host.select()
    card.set_ncr_bytes(5)
    host.xfer_many(host.frame(0, crc=0x95))
    assert host.read_n(6) == bytes([0xFF] * 5 + [0x01])
    card.set_ncr_bytes(0)
    host.xfer_many(host.frame(0, crc=0x95))
    assert host.xfer() == 0x01


def test_acmd41_polls_and_hcs(card, host):
    card.set_init_polls(0)
    host.power_up_clocks()
    host.select()
    assert host.command(0, crc=0x95) == 0x01
    assert host.acmd(41, 0x40000000) == 0x01  # SDHC without CMD8 first: stays idle
    assert host.command(8, 0x1AA, crc=0x87) == 0x01
    host.read_n(4)
    assert host.acmd(41, 0) == 0x01  # no HCS: stays idle
    assert host.acmd(41, 0x40000000) == 0x00


def test_commands_before_init_answer_idle_and_illegal(host):
    host.power_up_clocks()
    host.select()
    assert host.command(0, crc=0x95) == 0x01
    assert host.command(17, 0) == 0x05
    assert host.command(24, 0) == 0x05
    assert host.command(9) == 0x05
    assert host.command(60) == 0x05
    assert host.acmd(23, 1) == 0x05


def test_illegal_command_after_init(host):
    host.init()
    assert host.command(60) == 0x04
    assert host.command(12) == 0x04  # CMD12 outside a read
    assert host.command(8, 0x1AA) == 0x04  # CMD8 only in idle
    assert host.command(16, 512) == 0x00
    assert host.command(16, 1024) == 0x40
    assert host.command(16, 16) == 0x40  # SDHC: 512 only


# ---- reads ------------------------------------------------------------------------------------------------------------


def test_single_block_reads_match_the_image_with_crc16(image, card, host):
    host.init()
    for block in (0, 1, 777, card.capacity_blocks - 1):
        assert host.read_block(block) == file_block(image, block)
    assert card.blocks_read == 4


def test_access_bytes_and_cycles_delay_the_token(card, host):
    host.init()
    card.set_access_bytes(7)
    assert host.command(17, 3) == 0x00
    delay = 0
    while host.xfer() == 0xFF:
        delay += 1
    assert delay == 7
    host.read_n(514)
    card.set_access_bytes(0)
    access_cycles = 2900
    card.set_access_cycles(access_cycles)
    host.xfer_many(host.frame(17, 3))
    command_cycle = host.cycle - CYCLES_PER_BYTE
    assert host.read_n(2) == bytes([0xFF, 0x00])
    while True:
        token_cycle = host.cycle
        if host.xfer() != 0xFF:
            break
    assert access_cycles <= token_cycle - command_cycle < access_cycles + CYCLES_PER_BYTE
    host.read_n(514)


def test_multi_block_read_stopped_by_cmd12(image, card, host):
    host.init()
    assert host.command(18, 100) == 0x00
    for block in (100, 101, 102):
        token, data, crc = host.read_data_block()
        assert token == 0xFE and data == file_block(image, block) and crc == crc16(data)
    host.read_n(3)  # into the next block
    assert host.command(12, stuff=True) == 0x00
    busy, _ = host.wait_not_busy()
    assert busy >= 1  # R1b
    assert card.blocks_read == 3
    assert host.read_n(600) == b"\xff" * 600  # the stream stopped
    assert host.command(13) == 0x00 and host.xfer() == 0x00


def test_stuff_byte_after_cmd12_is_stream_data(image, card, host):
    host.init()
    card.set_access_bytes(0)
    assert host.command(18, 0) == 0x00
    assert host.xfer() == 0xFE
    stream = host.xfer_many(host.frame(12))  # data keeps coming while the command goes out
    stuff = host.xfer()
    assert stream + bytes([stuff]) == file_block(image, 0)[:7]
    assert host.read_n(2) == bytes([0xFF, 0x00])  # NCR 1, then R1


def test_multi_read_survives_deselect_between_blocks(image, host):
    host.init()
    assert host.command(18, 10) == 0x00
    for block in (10, 11, 12):
        host.select()
        token, data, _ = host.read_data_block()
        assert token == 0xFE and data == file_block(image, block)
        host.deselect()  # SdFat style: CS high between blocks
    host.select()
    assert host.command(12, stuff=True) == 0x00
    host.wait_not_busy()


def test_multi_read_past_the_end_gets_an_out_of_range_error_token(image, card, host):
    host.init()
    last = card.capacity_blocks - 1
    assert host.command(18, last) == 0x00
    token, data, _ = host.read_data_block()
    assert token == 0xFE and data == file_block(image, last)
    assert host.wait_token() == 0x08
    assert host.command(12, stuff=True) == 0x00
    host.wait_not_busy()
    assert host.command(13) == 0x00 and host.xfer() == 0x80  # out of range, cleared by reading
    assert host.command(13) == 0x00 and host.xfer() == 0x00


def test_out_of_range_addresses_are_parameter_errors(card, host):
    host.init()
    n = card.capacity_blocks
    assert host.command(17, n) == 0x40
    assert host.command(18, n + 5) == 0x40
    assert host.command(24, n) == 0x40
    assert host.command(25, 0xFFFFFFFF) == 0x40
    assert host.read_block(0)  # the card still works


# ---- writes -----------------------------------------------------------------------------------------------------------


def test_single_block_write_round_trip_and_busy_in_cycles(image, card, host):
    host.init()
    busy_cycles = 5000
    card.set_busy_cycles(busy_cycles)
    data = pattern(1)
    assert host.command(24, 42) == 0x00
    assert host.send_data(0xFE, data) == 0x05
    token_cycle = host.cycle - CYCLES_PER_BYTE
    assert host.xfer() == 0x00
    assert file_block(image, 42) != data  # still programming
    assert card.blocks_written == 0
    busy, ready_cycle = host.wait_not_busy()
    assert ready_cycle - token_cycle >= busy_cycles
    assert ready_cycle - token_cycle < busy_cycles + CYCLES_PER_BYTE
    assert busy + 1 == -(-busy_cycles // CYCLES_PER_BYTE) - 1  # every byte clocked before the busy time ends
    assert file_block(image, 42) == data
    assert card.blocks_written == 1
    assert host.read_block(42) == data


def test_busy_is_measured_in_cycles_not_bytes(card, host):
    host.init()
    card.set_busy_cycles(10_000)
    slow = SpiHost(card, cycles_per_byte=1000)
    slow.cycle = host.cycle
    assert slow.command(24, 1) == 0x00
    assert slow.send_data(0xFE, pattern(2)) == 0x05
    busy, _ = slow.wait_not_busy()
    assert busy == 9


def test_busy_survives_deselect_and_programming_finishes_in_time(image, card, host):
    host.init()
    card.set_busy_cycles(50_000)
    data = pattern(3)
    assert host.command(24, 5) == 0x00
    assert host.send_data(0xFE, data) == 0x05
    host.deselect()
    host.cycle += 10_000
    host.select()
    assert host.xfer() == 0x00  # reselected while busy: busy again
    assert host.xfer_many(host.frame(17, 5)) == bytes(6)  # a command while busy is ignored
    host.deselect()
    card.advance(host.cycle + 60_000)
    assert file_block(image, 5) == data
    host.cycle += 60_000
    host.select()
    assert host.xfer() == 0xFF
    assert host.read_block(5) == data


def test_multi_block_write_programs_exactly_its_blocks(image, card, host):
    host.init()
    card.set_busy_cycles(3000)
    before = image.read_bytes()
    blocks = {200 + i: pattern(10 + i) for i in range(5)}
    assert host.acmd(23, 5) == 0x00
    assert host.command(25, 200) == 0x00
    for data in blocks.values():
        assert host.send_data(0xFC, data) == 0x05
        busy, _ = host.wait_not_busy()
        assert busy > 0
    host.xfer(0xFD)
    assert host.xfer() == 0xFF  # NBR
    busy, _ = host.wait_not_busy()
    assert busy >= 1
    after = image.read_bytes()
    for block, data in blocks.items():
        assert after[block * BLOCK_BYTES : (block + 1) * BLOCK_BYTES] == data
    assert after[: 200 * BLOCK_BYTES] == before[: 200 * BLOCK_BYTES]
    assert after[205 * BLOCK_BYTES :] == before[205 * BLOCK_BYTES :]
    assert card.blocks_written == 5
    assert host.acmd(22) == 0x00
    token, count, crc = host.read_data_block(4)
    assert token == 0xFE and int.from_bytes(count, "big") == 5 and crc == crc16(count)
    assert host.command(13) == 0x00 and host.xfer() == 0x00


def test_stop_token_ends_a_multi_write(image, card, host):
    host.init()
    card.set_stop_busy_cycles(2000)
    assert host.command(25, 7) == 0x00
    assert host.send_data(0xFC, pattern(20)) == 0x05
    host.wait_not_busy()
    host.xfer(0xFD)
    host.xfer()
    busy, _ = host.wait_not_busy()
    assert busy >= 2000 // CYCLES_PER_BYTE - 1
    # Back in the transfer state: a block-like byte stream is no longer data.
    assert host.command(13) == 0x00 and host.xfer() == 0x00
    assert file_block(image, 8) != pattern(21)
    assert card.blocks_written == 1


def test_multi_write_survives_deselect_between_blocks(image, host):
    host.init()
    assert host.command(25, 30) == 0x00
    for i in range(3):
        host.select()
        host.wait_not_busy()
        assert host.send_data(0xFC, pattern(30 + i)) == 0x05
        host.deselect()
    host.select()
    host.wait_not_busy()
    host.xfer(0xFD)
    host.xfer()
    host.wait_not_busy()
    for i in range(3):
        assert file_block(image, 30 + i) == pattern(30 + i)


def test_deselect_mid_block_aborts_the_write(image, card, host):
    host.init()
    old = file_block(image, 9)
    assert host.command(24, 9) == 0x00
    host.xfer(0xFE)
    host.xfer_many(pattern(40)[:300])
    host.deselect()
    host.select()
    assert host.command(13) == 0x00 and host.xfer() == 0x00
    assert file_block(image, 9) == old
    assert card.blocks_written == 0
    # A multi-block write interrupted mid-block keeps the blocks before it and drops the session.
    assert host.command(25, 50) == 0x00
    assert host.send_data(0xFC, pattern(41)) == 0x05
    host.wait_not_busy()
    host.xfer(0xFC)
    host.xfer_many(pattern(42)[:100])
    host.deselect()
    host.select()
    assert host.command(13) == 0x00 and host.xfer() == 0x00
    assert file_block(image, 50) == pattern(41)
    assert file_block(image, 51) != pattern(42)


def test_deselect_mid_command_and_mid_read(image, card, host):
    host.init()
    host.xfer_many(host.frame(17, 3)[:3])
    host.deselect()
    host.select()
    assert host.read_n(20) == b"\xff" * 20  # the half command was dropped
    assert host.command(17, 4) == 0x00
    host.wait_token()
    host.read_n(100)
    host.deselect()  # mid-block: the read is abandoned
    host.select()
    assert host.read_n(600) == b"\xff" * 600
    assert card.blocks_read == 0
    assert host.read_block(4) == file_block(image, 4)


def test_command_instead_of_data_token_abandons_the_write(image, host):
    host.init()
    old = file_block(image, 11)
    assert host.command(24, 11) == 0x00
    assert host.command(13) == 0x00 and host.xfer() == 0x00
    assert file_block(image, 11) == old


def test_crc_mode_checks_commands_and_written_data(image, card, host):
    host.init()
    assert host.command(59, 1) == 0x00
    assert host.command(13, crc=0x01) == 0x08
    assert host.command(24, 12) == 0x00
    assert host.send_data(0xFE, pattern(50), crc=0x1234) == 0x0B
    assert host.xfer() == 0xFF  # no busy: nothing programmed
    assert file_block(image, 12) != pattern(50)
    assert host.write_block(12, pattern(50)) == 0x05
    assert file_block(image, 12) == pattern(50)
    assert host.command(59, 0) == 0x00
    assert host.command(13, crc=0x01) == 0x00
    host.xfer()


def test_erase_zeroes_the_range(image, card, host):
    host.init()
    card.set_busy_cycles(1000)
    assert host.command(38) == 0x10  # no range set: erase sequence error
    assert host.command(32, 60) == 0x00
    assert host.command(33, 62) == 0x00
    assert host.command(38) == 0x00
    busy, _ = host.wait_not_busy()
    assert busy >= 1
    for block in (60, 61, 62):
        assert file_block(image, block) == bytes(BLOCK_BYTES)
    assert file_block(image, 63) != bytes(BLOCK_BYTES)


# ---- faults, power ----------------------------------------------------------------------------------------------------


def test_removed_card_answers_ff_and_changes_nothing(image, card, host):
    host.init()
    before = image.read_bytes()
    commands = card.commands
    card.set_fault(FAULT_REMOVED)
    assert host.command(24, 3) == 0xFF
    assert host.xfer_many(b"\xfe" + pattern(60) + b"\x00\x00" + b"\xff" * 4) == b"\xff" * 519
    assert host.command(0, crc=0x95) == 0xFF
    assert image.read_bytes() == before
    assert card.commands == commands
    card.set_fault(FAULT_NONE)  # a card inserted: it needs the whole init again
    assert host.command(17, 0) == 0xFF
    assert host.init() == 0xC0FF8000


def test_write_error_fault_rejects_blocks(image, card, host):
    host.init()
    old = file_block(image, 20)
    card.set_fault(FAULT_WRITE_ERROR)
    assert host.write_block(20, pattern(70)) == 0x0D
    assert file_block(image, 20) == old
    assert card.blocks_written == 0
    assert host.command(13) == 0x00 and host.xfer() == 0x04  # R2: error
    card.set_fault(FAULT_NONE)
    assert host.write_block(20, pattern(70)) == 0x05
    assert file_block(image, 20) == pattern(70)


def test_full_fault_limits_writes(image, card, host):
    host.init()
    card.set_fault(FAULT_FULL)
    card.set_limit_block(100)
    assert host.command(24, 100) == 0x40
    assert host.command(25, 150) == 0x40
    assert host.write_block(99, pattern(80)) == 0x05
    assert file_block(image, 99) == pattern(80)
    # A run that crosses the limit: blocks below it are written, the first at the limit gets a write error.
    old = file_block(image, 100)
    assert host.command(25, 98) == 0x00
    assert host.send_data(0xFC, pattern(81)) == 0x05
    host.wait_not_busy()
    assert host.send_data(0xFC, pattern(82)) == 0x05
    host.wait_not_busy()
    assert host.send_data(0xFC, pattern(83)) == 0x0D
    host.wait_not_busy()
    host.xfer(0xFD)
    host.xfer()
    host.wait_not_busy()
    assert file_block(image, 98) == pattern(81)
    assert file_block(image, 99) == pattern(82)
    assert file_block(image, 100) == old
    assert host.acmd(22) == 0x00
    token, count, _ = host.read_data_block(4)
    assert int.from_bytes(count, "big") == 2
    assert host.read_block(50)  # reads are unaffected


def test_power_off_loses_the_block_being_programmed(image, card, host):
    host.init()
    card.set_busy_cycles(100_000)
    old = file_block(image, 33)
    assert host.command(24, 33) == 0x00
    assert host.send_data(0xFE, pattern(90)) == 0x05
    assert host.xfer() == 0x00
    card.power_off()
    assert host.xfer() == 0xFF  # no power: nothing drives MISO
    host.cycle += 1_000_000
    card.power_on()
    card.flush()
    assert file_block(image, 33) == old
    assert card.blocks_written == 0
    host.select()
    assert host.command(17, 33) == 0xFF  # needs the power-up clocks and CMD0 again
    host.init()
    assert host.read_block(33) == old


def test_power_cut_mid_multi_write_keeps_completed_blocks(image, card, host):
    host.init()
    card.set_busy_cycles(4000)
    old = [file_block(image, b) for b in range(300, 306)]
    assert host.command(25, 300) == 0x00
    for i in range(3):
        assert host.send_data(0xFC, pattern(100 + i)) == 0x05
        host.wait_not_busy()
    host.xfer(0xFC)
    host.xfer_many(pattern(103)[:200])  # the fourth block is half sent
    card.power_off()
    card.power_on()
    with open(image, "rb") as f:  # in the file right away, not only after a flush
        f.seek(300 * BLOCK_BYTES)
        got = [f.read(BLOCK_BYTES) for _ in range(6)]
    assert got[:3] == [pattern(100 + i) for i in range(3)]
    assert got[3:] == old[3:]
    assert card.blocks_written == 3


def test_power_cut_after_busy_ended_keeps_the_block(image, card, host):
    host.init()
    card.set_busy_cycles(1000)
    assert host.command(24, 34) == 0x00
    assert host.send_data(0xFE, pattern(110)) == 0x05
    host.deselect()
    card.advance(host.cycle + 1000)  # time passes with no bus activity
    card.power_off()
    assert file_block(image, 34) == pattern(110)


def test_close_commits_and_the_image_is_durable(tmp_path):
    path = create_image(tmp_path / "empty.img", IMAGE_BYTES)
    card = SdCardModel(path)
    host = SpiHost(card)
    host.init()
    card.set_busy_cycles(10**9)
    assert host.command(24, 1) == 0x00
    assert host.send_data(0xFE, pattern(120)) == 0x05
    card.flush()
    assert file_block(path, 1) == bytes(BLOCK_BYTES)  # still programming: flush writes only finished blocks
    card.close()
    assert file_block(path, 1) == pattern(120)
    assert os.path.getsize(path) == IMAGE_BYTES


# ---- SDSC -------------------------------------------------------------------------------------------------------------


def test_sdsc_is_byte_addressed_with_a_csd_1(tmp_path):
    path = tmp_path / "sdsc.img"
    path.write_bytes(random.Random(5).randbytes(256 * 1024))
    with SdCardModel(path, kind=KIND_SDSC) as card:
        host = SpiHost(card)
        ocr = host.init(hcs=False)
        assert ocr == 0x80FF8000  # ready, no CCS
        csd = host.register(9)
        assert bits(csd, 127, 2) == 0
        c_size, mult, bl_len = bits(csd, 73, 12), bits(csd, 49, 3), bits(csd, 83, 4)
        assert (c_size + 1) * (1 << (mult + 2)) * (1 << bl_len) == 256 * 1024
        assert host.read_block(3 * BLOCK_BYTES) == file_block(path, 3)
        assert host.command(24, 100) == 0x20  # misaligned write
        assert host.write_block(4 * BLOCK_BYTES, pattern(130)) == 0x05
        assert file_block(path, 4) == pattern(130)
        assert host.command(16, 16) == 0x00  # partial reads
        assert host.command(17, 5 * BLOCK_BYTES + 32) == 0x00
        token, data, crc = host.read_data_block(16)
        assert token == 0xFE and crc == crc16(data)
        assert data == file_block(path, 5)[32:48]
        assert host.command(17, 5 * BLOCK_BYTES + 500) == 0x20  # crosses a block
        assert host.command(24, 6 * BLOCK_BYTES) == 0x40  # writes need 512
        assert host.command(17, 256 * 1024) == 0x40


# ---- open errors and the wrapper --------------------------------------------------------------------------------------


def test_open_rejects_bad_images(tmp_path):
    with pytest.raises(SdCardError, match="cannot open"):
        SdCardModel(tmp_path / "missing.img")
    odd = tmp_path / "odd.img"
    odd.write_bytes(bytes(1000))
    with pytest.raises(SdCardError, match="multiple of 512"):
        SdCardModel(odd)
    small = create_image(tmp_path / "small.img", 64 * 1024)
    with pytest.raises(SdCardError, match="SDHC"):
        SdCardModel(small, kind=KIND_SDHC)
    SdCardModel(small, kind=KIND_SDSC).close()
    with pytest.raises(SdCardError):
        create_image(tmp_path / "bad.img", 100)


def test_faults_can_be_cleared_and_unknown_faults_ignored(image, card, host):
    host.init()
    card.set_fault(99)
    assert host.write_block(0, pattern(140)) == 0x05
    card.set_fault(FAULT_FULL)
    card.set_fault(FAULT_NONE)
    assert host.write_block(1, pattern(141)) == 0x05
    assert card.blocks_written == 2


# ---- stalls ---------------------------------------------------------------------------------------------------------


def multi_write_busy(host, first_block: int, blocks: list[bytes]) -> list[int]:
    """A CMD25 of the blocks; each block's busy in cycles, from its data response to the first ready byte."""
    assert host.command(25, first_block) == 0x00
    busy = []
    for data in blocks:
        assert host.send_data(0xFC, data) == 0x05
        response_cycle = host.cycle - CYCLES_PER_BYTE
        _, ready_cycle = host.wait_not_busy(limit=1_000_000)
        busy.append(ready_cycle - response_cycle)
    host.xfer(0xFD)
    host.xfer()
    host.wait_not_busy()
    return busy


def test_every_nth_block_stalls_and_its_data_arrives_intact(image, card, host):
    host.init()
    card.set_busy_cycles(3000)
    card.set_stall(4_000_000, every=3)  # 250 ms at 16 MHz, the SD spec's longest SDHC write busy
    blocks = [pattern(200 + i) for i in range(7)]
    busy = multi_write_busy(host, 400, blocks)
    stalled = [i for i, b in enumerate(busy) if b >= 4_000_000]
    assert stalled == [2, 5]  # the 3rd and the 6th block
    assert all(3000 <= b < 3000 + 2 * CYCLES_PER_BYTE for i, b in enumerate(busy) if i not in stalled)
    assert all(b < 4_000_000 + 2 * CYCLES_PER_BYTE for b in busy)
    assert card.stalls == 2
    assert [file_block(image, 400 + i) for i in range(7)] == blocks
    assert card.blocks_written == 7


def test_random_stalls_are_the_same_for_the_same_seed(tmp_path):
    def stalled_blocks(seed: int) -> list[int]:
        path = create_image(tmp_path / f"card{seed}.img", IMAGE_BYTES)
        with SdCardModel(path) as card:
            host = SpiHost(card)
            host.init()
            card.set_stall(20_000, chance=0.25, seed=seed)
            busy = multi_write_busy(host, 10, [pattern(i) for i in range(200)])
            assert card.stalls == sum(b >= 20_000 for b in busy)
            return [i for i, b in enumerate(busy) if b >= 20_000]

    first = stalled_blocks(7)
    assert stalled_blocks(7) == first
    assert 25 <= len(first) <= 75  # about a quarter of 200
    assert stalled_blocks(8) != first


def test_stall_next_stalls_one_block_and_a_power_cut_in_it_loses_that_block(image, card, host):
    host.init()
    card.set_busy_cycles(2000)
    old = file_block(image, 61)
    assert multi_write_busy(host, 60, [pattern(300)])[0] < 2000 + 2 * CYCLES_PER_BYTE
    card.stall_next(1_000_000)
    assert host.command(24, 61) == 0x00
    assert host.send_data(0xFE, pattern(301)) == 0x05
    stall_from = host.cycle - CYCLES_PER_BYTE
    assert card.stalls == 1 and abs(card.last_stall_cycle - stall_from) <= CYCLES_PER_BYTE
    host.cycle += 900_000
    assert host.xfer() == 0x00  # still busy 900,000 cycles later
    card.power_off()  # the block being programmed is lost, as in any busy time
    card.power_on()
    assert file_block(image, 61) == old
    host.init()
    assert host.write_block(62, pattern(302)) == 0x05  # the next block: no stall
    assert card.stalls == 1
