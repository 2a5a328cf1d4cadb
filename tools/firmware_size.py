"""Print each firmware image's flash and static RAM use and fail when the RedBoard's exceeds its budget.

Flash is .text + .data, static RAM .data + .bss + .noinit, read from `avr-size -A`. The budget
(60 % of each, issue 3) leaves room to grow; the stack and the serial buffers need what remains.
"""

import subprocess
import sys
from pathlib import Path

# env -> (flash bytes available to the sketch, SRAM bytes, budget fraction or None to report only).
BOARDS = {
    "redboard_offline": (32256, 2048, 0.60),
    "mega_offline": (253952, 8192, None),
}


def sections(elf: Path) -> dict[str, int]:
    """Section sizes in bytes from avr-size -A."""
    out = subprocess.run(["avr-size", "-A", "-d", str(elf)], check=True, capture_output=True, text=True).stdout
    sizes = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) >= 2 and parts[0].startswith(".") and parts[1].isdigit():
            sizes[parts[0]] = int(parts[1])
    return sizes


def main() -> int:
    failed = False
    for env, (flash_max, ram_max, budget) in BOARDS.items():
        elf = Path(".pio/build") / env / "firmware.elf"
        if not elf.exists():
            print(f"{env}: {elf} missing (run make firmware)")
            failed = True
            continue
        s = sections(elf)
        flash = s.get(".text", 0) + s.get(".data", 0)
        ram = s.get(".data", 0) + s.get(".bss", 0) + s.get(".noinit", 0)
        verdict = ""
        if budget is not None:
            over = flash > budget * flash_max or ram > budget * ram_max
            verdict = f"  budget {budget:.0%}: {'OVER' if over else 'ok'}"
            failed |= over
        print(
            f"{env:18s} flash {flash:6d} / {flash_max} B ({flash / flash_max:5.1%})   "
            f"static RAM {ram:5d} / {ram_max} B ({ram / ram_max:5.1%}){verdict}"
        )
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
