"""The landfish command line as the tests run it: the installed script in a fresh process, and the check every user
mistake must pass (one line on stderr, a non-zero exit, no traceback). Shared by the test files and conftest's cli."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

LANDFISH = str(Path(sys.executable).with_name("landfish"))
HANG_GUARD_S = 600  # only against a hang: no test here asserts how fast a command is


def landfish(*args, timeout: float = HANG_GUARD_S) -> subprocess.CompletedProcess:
    """Run `landfish ARGS...`; its exit status, stdout and stderr."""
    return subprocess.run([LANDFISH, *map(str, args)], capture_output=True, text=True, timeout=timeout, env=dict(os.environ))


def one_line_error(result: subprocess.CompletedProcess, needle: str, code: int | None = None) -> str:
    """Assert a refusal: a non-zero exit (code, when given), one line on stderr holding needle, no traceback."""
    lines = result.stderr.strip().splitlines()
    assert result.returncode != 0 and (code is None or result.returncode == code), result
    assert "Traceback" not in result.stderr and len(lines) == 1 and needle in lines[0], result.stderr
    return lines[0]
