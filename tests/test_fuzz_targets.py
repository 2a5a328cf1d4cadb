"""The firmware's fuzz targets (firmware/fuzz, built and run by tools/fuzz.py, docs/fuzzing.md).

Each target builds with Debian's clang under ASan and UBSan (tools/setup_debian.sh installs it: a missing compiler is
a failure, not a skip), replays every seed and regression input with no sanitizer report or failed check, and then
fuzzes for a fixed number of runs from a fixed seed (a count, not a time, so the result does not depend on the
machine's load). The seed corpora must be what tools/fuzz_seeds.py makes.
"""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # for tools/

from tools import fuzz, fuzz_seeds  # noqa: E402

RUNS = 1000  # per target: 1 to 4 s each under the sanitizers ...
RUNS_SLOW = {"logger_card": 300}  # ... but a whole logger session per input
REPORTS = (
    "ERROR: AddressSanitizer",
    "ERROR: LeakSanitizer",
    "runtime error:",
    "FUZZ_CHECK failed",
    "ERROR: libFuzzer",
    "deadly signal",
)


@pytest.fixture(scope="module")
def executables():
    return fuzz.build_all(list(fuzz.TARGETS))


def _clean(output: str) -> list[str]:
    return [r for r in REPORTS if r in output]


def test_seed_corpora_are_current():
    assert fuzz_seeds.main(["--check"]) == 0, "run tools/fuzz_seeds.py"


@pytest.mark.parametrize("name", list(fuzz.TARGETS))
def test_target_is_instrumented(executables, name):
    symbols = subprocess.run(["nm", str(executables[name])], capture_output=True, text=True, check=True).stdout
    for needed in ("LLVMFuzzerTestOneInput", "__asan_report_load1", "__ubsan_handle_", "__sanitizer_cov_"):
        assert needed in symbols, f"{name} lacks {needed}"


@pytest.mark.parametrize("name", list(fuzz.TARGETS))
def test_replays_its_corpus_and_regressions(executables, name):
    inputs = fuzz.seed_inputs(name)
    assert len([p for p in inputs if p.parent.name == "corpus"]) >= 4, f"{name} has too few seeds"
    result = fuzz.replay(name, executables[name])
    output = result.stdout + result.stderr
    assert result.returncode == 0 and not _clean(output), output[-3000:]
    assert output.count("Executed ") == len(inputs), "every input ran"


@pytest.mark.parametrize("name", list(fuzz.TARGETS))
def test_fuzzes_briefly_without_a_finding(executables, name, tmp_path):
    runs = RUNS_SLOW.get(name, RUNS)
    result = fuzz.fuzz(name, runs=runs, seed=1, work=tmp_path / "corpus")
    assert result.returncode == 0 and not result.crashes and not _clean(result.log), result.log[-3000:]
    assert result.executions >= runs and result.cov > 0 and result.ft >= result.cov


def test_parse_log_reads_figures_and_crashes():
    log = (
        "#2\tINITED cov: 10 ft: 11 corp: 1/1b exec/s: 0 rss: 30Mb\n"
        "#4096\tpulse  cov: 40 ft: 90 corp: 9/99b lim: 4 exec/s: 2048 rss: 31Mb\n"
        "==1== ERROR: AddressSanitizer: heap-buffer-overflow\n"
        "artifact_prefix='x/'; Test unit written to x/crash-0123abcd\n"
        "stat::number_of_executed_units: 4100\nstat::average_exec_per_sec:     2050\n"
    )
    r = fuzz.parse_log("t", 1, log)
    assert (r.executions, r.exec_per_s, r.cov, r.ft, r.corpus_units) == (4100, 2050, 40, 90, 9)
    assert r.crashes == [Path("x/crash-0123abcd")]
    assert "crash-0123abcd" in fuzz.report([r])
