"""Writes the table of every `--rig-set` name in docs/trial.md from the settings' declarations.

    python -m hil_sim.rig.rig_set_doc            # rewrite the table
    python -m hil_sim.rig.rig_set_doc --check    # exit 1 (and say so) if it is stale

tests/test_settings.py fails when the committed table differs from what this writes.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hil_sim.rig.landfish_rig import SEED_SETTING, rig_set_groups
from hil_sim.settings import SettingsTable

DOC_PATH = Path(__file__).resolve().parents[2] / "docs" / "trial.md"
GENERATOR = "hil_sim/rig/rig_set_doc.py"
BEGIN = f"<!-- BEGIN GENERATED rig-set: {GENERATOR} writes this table from the settings' declarations, do not edit -->"
END = "<!-- END GENERATED rig-set -->"
GROUP_TITLES = {"plant": "drive plant", "logger": "logger", "landfish": "landfish"}


def rig_set_table() -> str:
    """The markdown table: every name --rig-set reaches, by group, with unit, allowed values, default and meaning."""
    lines = ["| Name | Unit | Allowed | Default | Meaning |", "|---|---|---|---|---|"]
    for group, table, hidden in rig_set_groups():
        lines.append(f"| **{GROUP_TITLES[group]}** | | | | |")
        lines += table.markdown_rows(skip=hidden)
    lines.append("| **all random sources** | | | | |")
    lines += SettingsTable("", (SEED_SETTING,)).markdown_rows()
    return "\n".join(lines)


def update_doc(text: str) -> str:
    """text with its generated section replaced by the table; SystemExit if a marker is missing."""
    if BEGIN not in text or END not in text:
        raise SystemExit(f"{DOC_PATH}: missing the markers of the generated rig-set section:\n{BEGIN}\n{END}")
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    return f"{head}{BEGIN}\n{rig_set_table()}\n{END}{tail}"


def main(argv: list[str] | None = None) -> int:
    """Rewrites (or with --check, verifies) docs/trial.md's table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only report whether the table is up to date")
    args = parser.parse_args(argv)
    text = DOC_PATH.read_text()
    wanted = update_doc(text)
    if args.check:
        if wanted != text:
            print(f"stale: {DOC_PATH} (run python -m hil_sim.rig.rig_set_doc)", file=sys.stderr)
        return 0 if wanted == text else 1
    if wanted != text:
        DOC_PATH.write_text(wanted)
        print(f"wrote {DOC_PATH}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
