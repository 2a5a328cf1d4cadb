"""Runs the portable firmware libraries' doctest host tests and compiles each library for the AVR.

The host tests are PlatformIO's: `pio test -e native_offline` builds each suite firmware/tests/test_<library>/ (with
the doctest main at the root of firmware/tests) and the libraries it includes, with the host's g++
(tools/platformio/native-offline), and runs it, as a user does (the drive application's suite among them, against
the fake ports and the simulated tail of firmware/tests/test_drive_app/drive_fakes.h); the logger application's suite runs in
`pio test -e native_logger_offline` (the same, built against the logger's protocol), and so does the parameter table
both boards share (lib/params), once against each board's protocol. Every source of a library in LIBRARIES has its
test_<source>.cpp in its library's suite.
"""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LIB = ROOT / "firmware" / "lib"
PROTO = LIB / "proto"
TESTS = ROOT / "firmware" / "tests"
# Portable libraries (no Arduino, no avr headers) and the AVR they are compile-checked for.
LIBRARIES = {
    "core": "atmega328p",
    "params": "atmega328p",
    "drive_app": "atmega328p",
    "storage": "atmega2560",
    "logfmt": "atmega2560",
    "sensors": "atmega2560",
    "logger_app": "atmega2560",
}
# Libraries built against the logger's protocol (proto_defs.h picks proto_defs_logger.h); their suites run in
# `pio test -e native_logger_offline`.
LOGGER_SPEC = {"logger_app"}
# Libraries in both firmwares, each built against its board's protocol: also compiled for the Mega against the
# logger's, and their suites run in both host environments.
BOTH_SPECS = {"params": "atmega2560"}
PRESENT = [name for name in LIBRARIES if (LIB / name).is_dir()]
PROTO_SOURCES = sorted(PROTO.glob("*.cpp"))
# Host tests of the protocol library's CRC and of its line assembler's receive-overflow handling live with the core's (the
# rest of proto: firmware/tests_proto).
EXTRA_TESTS = {"core": ["test_crc16.cpp", "test_proto_line.cpp"]}


def _sources(name):
    return sorted((LIB / name).glob("*.cpp"))


def _tests(name):
    """The test files of a library's suite."""
    suite = TESTS / f"test_{name}"
    return [*(suite / f"test_{src.stem}.cpp" for src in _sources(name)), *(suite / f for f in EXTRA_TESTS.get(name, []))]


def _include_flags():
    return [f"-I{LIB / name}" for name in PRESENT] + [f"-I{PROTO}"]


def _avr_builds(name):
    """(mcu, flags) of each AVR build a library is compile-checked in."""
    builds = [(LIBRARIES[name], ["-DPROTO_SPEC_LOGGER"] if name in LOGGER_SPEC else [])]
    if name in BOTH_SPECS:
        builds.append((BOTH_SPECS[name], ["-DPROTO_SPEC_LOGGER"]))
    return builds


AVR_FLAGS = ["-Os", "-std=gnu++11", "-Wall", "-Wextra", "-Werror", "-c"]


def _run(cmd, **kwargs):
    return subprocess.run(cmd, capture_output=True, text=True, timeout=300, **kwargs)


def _need(tool):
    # `make test` installs the toolchain (tools/setup_debian.sh): a missing tool is a failure, not a skip.
    assert shutil.which(tool) is not None, f"{tool} is not installed: run tools/setup_debian.sh"


@pytest.mark.parametrize("name", PRESENT)
def test_sources_present(name):
    assert _sources(name), f"no sources in {LIB / name}"
    for test in _tests(name):
        assert test.exists(), f"{test.name} is missing: every library source has a host test file"


def test_every_test_file_belongs_to_a_library():
    claimed = {path for name in PRESENT for path in _tests(name)}
    orphans = sorted(str(p.relative_to(TESTS)) for p in TESTS.glob("test_*/test_*.cpp") if p not in claimed)
    assert not orphans, f"test files that no library's test program builds: {orphans}"
    # PlatformIO compiles the root's sources into every suite: only the doctest main belongs there.
    assert sorted(p.name for p in TESTS.glob("*.cpp")) == ["test_main.cpp"]


def _pio_env():
    """The environment `make` gives PlatformIO: its packages in the repo, no telemetry, no update checks."""
    env = dict(os.environ)
    env.setdefault("PLATFORMIO_CORE_DIR", str(ROOT / ".pio-core"))
    env.update(
        PLATFORMIO_SETTING_ENABLE_TELEMETRY="No",
        PLATFORMIO_SETTING_CHECK_PLATFORMIO_INTERVAL="36500",
        PLATFORMIO_DISABLE_PROGRESSBAR="true",
    )
    return env


def _passed_files(stdout):
    """Names of the test files with a passed doctest case in a `pio test` output."""
    passed = [line for line in stdout.splitlines() if line.endswith("[PASSED]") and ".cpp:" in line]
    return {line.split(":", 1)[0].rsplit("/", 1)[-1] for line in passed}


def test_host_unit_tests_through_platformio():
    _need("g++")
    env = _pio_env()
    pio = Path(sys.executable).with_name("pio")
    stdout = ""
    passed_in = {}
    scons = _run([sys.executable, str(ROOT / "tools" / "platformio" / "install_offline_scons.py")], env=env)
    assert scons.returncode == 0, scons.stderr
    for pio_env in ("native_offline", "native_logger_offline"):
        result = _run([str(pio), "test", "-e", pio_env], cwd=ROOT, env=env)
        report = result.stdout + result.stderr
        assert result.returncode == 0, f"pio test -e {pio_env} failed:\n{report[-6000:]}"
        stdout += result.stdout
        passed_in[pio_env] = _passed_files(result.stdout)
    # One line per doctest case; every test file contributes and none failed.
    assert not [line for line in stdout.splitlines() if "[FAILED]" in line]
    files = _passed_files(stdout)
    for name in PRESENT:
        for test in _tests(name):
            assert test.name in files, f"{test.name} ran no test case"
            if name in BOTH_SPECS:
                for pio_env, env_files in passed_in.items():
                    assert test.name in env_files, f"{test.name} ran no test case in {pio_env}"


@pytest.mark.parametrize("name", PRESENT)
def test_library_compiles_for_its_avr(tmp_path, name):
    _need("avr-g++")
    for mcu, spec in _avr_builds(name):
        for src in _sources(name):
            obj = tmp_path / f"{src.stem}.o"
            build = _run(["avr-g++", f"-mmcu={mcu}", *AVR_FLAGS, *spec, *_include_flags(), str(src), "-o", str(obj)])
            assert build.returncode == 0, f"avr-g++ ({mcu} {spec}) failed on {src.name}:\n{build.stdout}{build.stderr}"
            assert obj.stat().st_size > 0


def _sram_bytes(obj):
    """Bytes of .data, .bss and .rodata sections (all of which end up in SRAM on the AVR)."""
    dump = _run(["avr-objdump", "-h", str(obj)])
    assert dump.returncode == 0, dump.stderr
    total = 0
    for line in dump.stdout.splitlines():
        parts = line.split()
        if len(parts) >= 3 and parts[0].isdigit() and parts[1].startswith((".data", ".bss", ".rodata")):
            total += int(parts[2], 16)
    return total


def test_parameter_table_keeps_its_table_out_of_sram(tmp_path):
    # The table is the protocol's, in flash (proto_rom.h); param_table itself holds only short status names.
    _need("avr-g++")
    _need("avr-objdump")
    for mcu, spec in _avr_builds("params"):
        obj = tmp_path / f"param_table_{mcu}.o"
        build = _run(
            [
                "avr-g++",
                f"-mmcu={mcu}",
                *AVR_FLAGS,
                *spec,
                *_include_flags(),
                str(LIB / "params" / "param_table.cpp"),
                "-o",
                str(obj),
            ]
        )
        assert build.returncode == 0, build.stderr
        assert _sram_bytes(obj) < 128


def _s32(v: int) -> int:
    return v - (1 << 32) if v >= 1 << 31 else v


@pytest.mark.emu
def test_fixed_point_multiplies_are_exact_on_the_avr(tmp_path):
    """The AVR's hand-written 16 x 16 bit multiplies and the q15 multiply give the exact products (1,200 cases)."""
    from hil_sim.emu import Chip

    _need("avr-g++")
    fixtures = ROOT / "tests" / "emu_fixtures"
    elf = tmp_path / "fixed_point_check.elf"
    build = _run(
        [
            "avr-g++",
            "-mmcu=atmega328p",
            "-DF_CPU=16000000UL",
            "-Os",
            "-std=gnu++11",
            "-Wall",
            "-Wextra",
            "-Werror",
            f"-I{fixtures}",
            f"-I{LIB / 'core'}",
            str(fixtures / "fixed_point_check.cpp"),
            str(LIB / "core" / "fixed_point.cpp"),
            "-o",
            str(elf),
        ]
    )
    assert build.returncode == 0, build.stderr
    out = b""
    with Chip("atmega328p", 16_000_000, elf) as chip:
        while b"done\n" not in out:
            assert chip.cycle < 16_000_000 * 20, "the check program did not finish"
            chip.run_until(chip.cycle + 1_600_000)
            out += chip.uart_read()
    rows = [line.split() for line in out.decode().splitlines() if line and line != "done"]
    assert len(rows) == 1200
    for kind, a_hex, b_hex, r_hex in rows:
        a, b, r = _s32(int(a_hex, 16)), _s32(int(b_hex, 16)), _s32(int(r_hex, 16))
        expected = a * b if kind in "su" else (a * b) >> 15  # Python's >> floors, as fixed_mul_q15 does
        assert r == expected, f"{kind}: {a} x {b} gave {r}, not {expected}"
