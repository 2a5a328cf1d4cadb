"""Shared fixtures: the reference rig's parameters, lossless and lossy variants; firmware variants built on demand."""

import os
import subprocess
import sys
from pathlib import Path

import pytest
from cli_run import HANG_GUARD_S, landfish, one_line_error

from hil_sim.emu.chip import NO_EMULATOR_ENV
from hil_sim.params import load_params


@pytest.fixture(autouse=True)
def _emulator_only_when_marked(request, monkeypatch):
    """A test that runs firmware in the emulator must say so (@pytest.mark.emu), so `-m "not emu"` is a true subset
    for machines without simavr: unmarked, the emulator is switched off for it and its subprocesses."""
    if request.node.get_closest_marker("emu") is None:
        monkeypatch.setenv(NO_EMULATOR_ENV, "1")


@pytest.fixture(scope="session")
def params():
    return load_params()


@pytest.fixture(scope="session")
def lossless(params):
    return params.replace(Cd1=0.0, Cd2=0.0, mu_k=0.0, c1=0.0, c2=0.0, k1=0.0)


@pytest.fixture(scope="session")
def firmware_variant(tmp_path_factory):
    """build(env, **defines) -> Path: a board's firmware built by PlatformIO with extra -D defines (a deliberately
    changed constant), into its own build folder, so the checkout's .pio/build stays as it is."""
    root = Path(__file__).resolve().parents[1]
    pio = Path(sys.executable).with_name("pio")
    built: dict[tuple, Path] = {}

    def build(env: str, **defines) -> Path:
        key = (env, tuple(sorted(defines.items())))
        if key not in built:
            out = tmp_path_factory.mktemp(f"variant-{env}")
            flags = " ".join(f"-D{name}={value}" for name, value in sorted(defines.items()))
            environ = dict(
                os.environ,
                PLATFORMIO_BUILD_DIR=str(out),
                PLATFORMIO_BUILD_FLAGS=flags,
                PLATFORMIO_SETTING_ENABLE_TELEMETRY="No",
                PLATFORMIO_SETTING_CHECK_PLATFORMIO_INTERVAL="36500",
                PLATFORMIO_DISABLE_PROGRESSBAR="true",
            )
            environ.setdefault("PLATFORMIO_CORE_DIR", str(root / ".pio-core"))
            run = subprocess.run([str(pio), "run", "-e", env], cwd=root, env=environ, capture_output=True, text=True, timeout=600)
            assert run.returncode == 0, f"building the {env} variant failed:\n{(run.stdout + run.stderr)[-4000:]}"
            built[key] = out / env / "firmware.elf"
        return built[key]

    return build


class Cli:
    """The landfish command line in a fresh process, and the check every user mistake must pass (tests/cli_run.py)."""

    def run(self, *args, timeout: float = HANG_GUARD_S) -> subprocess.CompletedProcess:
        return landfish(*args, timeout=timeout)

    def refused(self, *args, needle: str, code: int | None = None) -> str:
        """Run a command that must be refused: a non-zero exit (code, when given), one line on stderr holding
        needle, no traceback. Returns the line."""
        return one_line_error(self.run(*args), needle, code)


@pytest.fixture(scope="session")
def cli() -> Cli:
    return Cli()
