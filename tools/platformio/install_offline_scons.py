"""Install the offline stand-in for PlatformIO's tool-scons package (its registry is unreachable here).

PlatformIO runs every build through $PLATFORMIO_CORE_DIR/packages/tool-scons/scons.py. This
writes that folder with a scons.py that runs SCons from the `scons` package on PyPI, marked with the
version PlatformIO asks for, so `pio run` works with no network. Idempotent.
"""

import json
import os
import sys
from pathlib import Path

from platformio.dependencies import get_core_dependencies

SCONS_PY = """# Offline stand-in written by tools/platformio/install_offline_scons.py: runs SCons from PyPI.
import sys

from SCons.Script import main

sys.exit(main())
"""


def main() -> int:
    core_dir = Path(os.environ.get("PLATFORMIO_CORE_DIR", Path.home() / ".platformio"))
    version = get_core_dependencies()["tool-scons"].lstrip("~^=<> ")
    target = core_dir / "packages" / "tool-scons"
    target.mkdir(parents=True, exist_ok=True)
    (target / "package.json").write_text(json.dumps({"name": "tool-scons", "version": version}) + "\n")
    meta = {
        "type": "tool",
        "name": "tool-scons",
        "version": version,
        "spec": {"owner": "platformio", "id": None, "name": "tool-scons", "requirements": None, "uri": None},
    }
    (target / ".piopm").write_text(json.dumps(meta) + "\n")
    (target / "scons.py").write_text(SCONS_PY)
    print(f"tool-scons {version} stand-in in {target}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
