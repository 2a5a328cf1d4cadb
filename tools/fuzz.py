"""Builds and runs the firmware's libFuzzer targets (firmware/fuzz/<target>/), on the host, under ASan and UBSan.

Each target is one harness, fuzz_<name>.cpp, compiled with Debian's clang (tools/setup_debian.sh installs it) together
with the portable libraries of firmware/lib it exercises, against the drive's or the logger's protocol. Its seed corpus
is firmware/fuzz/<target>/corpus/ (made by tools/fuzz_seeds.py), the inputs of bugs it found and that are now fixed are
in firmware/fuzz/<target>/regressions/; new inputs a run finds go to build/fuzz/<target>/corpus/, crashes to
build/fuzz/<target>/crashes/.

    python tools/fuzz.py run [--seconds 60] [--fresh] [--no-coverage] [TARGET ...]   fuzz each target, then report
    python tools/fuzz.py replay [TARGET ...]                                         run every corpus and regression input
    python tools/fuzz.py build [TARGET ...]

`run` prints, per target: executions, executions per second, libFuzzer's coverage figures (cov: edges, ft: features),
the line coverage of the firmware/lib sources over the whole corpus (llvm-cov, from a second, coverage-instrumented
build) and the crashes found; it exits 1 if any target crashed.
"""

import argparse
import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LIB = ROOT / "firmware" / "lib"
FUZZ = ROOT / "firmware" / "fuzz"
TESTS = ROOT / "firmware" / "tests"
BUILD = ROOT / "build" / "fuzz"
LLVM_VERSION = "14"  # Debian 12's clang; its libFuzzer and sanitizer runtimes come from libclang-rt-14-dev

# The test fakes get no coverage feedback (firmware/fuzz/coverage_ignore.txt): the fuzzer steers by the firmware's code.
SANITIZE = [
    "-fsanitize=fuzzer,address,undefined",
    "-fno-sanitize-recover=all",
    f"-fsanitize-coverage-ignorelist={FUZZ / 'coverage_ignore.txt'}",
]
COVERAGE = ["-fsanitize=fuzzer", "-fprofile-instr-generate", "-fcoverage-mapping"]
CXXFLAGS = ["-std=c++17", "-g", "-O1", "-fno-omit-frame-pointer", "-Wall", "-Wextra", "-Werror"]
# Per input: a unit slower than this is a hang (the harnesses bound their work far below it).
TIMEOUT_S = 20


@dataclass(frozen=True)
class Target:
    """A fuzz target: its harness, the libraries it links (folders of firmware/lib) and the protocol it speaks."""

    name: str
    source: str  # relative to firmware/fuzz
    libs: tuple[str, ...]
    logger_spec: bool = False
    measured: tuple[str, ...] = ()  # the firmware/lib files its line coverage is over (globs); () for all it links
    max_len: int = 0  # libFuzzer's -max_len; 0: its default (4,096 bytes, or the largest seed)

    @property
    def folder(self) -> Path:
        return FUZZ / self.name


TARGETS = {
    t.name: t
    for t in (
        Target("drive_proto", "drive_proto/fuzz_drive_proto.cpp", ("proto", "params", "drive_app", "core")),
        Target(
            "logger_proto",
            "logger_proto/fuzz_logger_proto.cpp",
            ("proto", "params", "logger_app", "storage", "logfmt", "sensors"),
            logger_spec=True,
        ),
        Target(
            "logger_card",
            "logger_card/fuzz_logger_card.cpp",
            ("proto", "params", "logger_app", "storage", "logfmt", "sensors"),
            logger_spec=True,
        ),
        Target("params_drive", "params/fuzz_params.cpp", ("proto", "params"), measured=("params/*",)),
        Target("params_logger", "params/fuzz_params.cpp", ("proto", "params"), logger_spec=True, measured=("params/*",)),
        Target("fat32", "fat32/fuzz_fat32.cpp", ("storage",), measured=("storage/fat32.*",)),
        # A session's MISO stream runs through several 512-byte blocks before its writes' data responses.
        Target("sd_spi", "sd_spi/fuzz_sd_spi.cpp", ("storage",), measured=("storage/sd_spi.*",), max_len=8192),
    )
}


class FuzzError(RuntimeError):
    """A target would not build, or a tool is missing."""


def tool(name: str) -> str:
    """The versioned LLVM tool (clang++-14, llvm-cov-14, ...), or the unversioned one; FuzzError if neither."""
    for candidate in (f"{name}-{LLVM_VERSION}", name):
        path = shutil.which(candidate)
        if path:
            return path
    raise FuzzError(f"{name}-{LLVM_VERSION} is not installed: run tools/setup_debian.sh")


def _sources(target: Target) -> list[Path]:
    return [FUZZ / target.source, *(src for lib in target.libs for src in sorted((LIB / lib).glob("*.cpp")))]


def _command(target: Target, out: Path, coverage: bool) -> list[str]:
    defines = ["-DPROTO_SPEC_LOGGER"] if target.logger_spec else []
    includes = [f"-I{LIB / lib}" for lib in target.libs]
    return [
        tool("clang++"),
        *CXXFLAGS,
        *(COVERAGE if coverage else SANITIZE),
        *defines,
        *includes,
        *map(str, _sources(target)),
        "-o",
        str(out),
    ]


def _inputs_digest(command: list[str]) -> str:
    """Digest of the compile command and of every source and header it may read."""
    h = hashlib.sha256("\0".join(command).encode())
    for folder in (LIB, FUZZ, TESTS):
        for path in sorted(folder.rglob("*")):
            if path.suffix in (".h", ".cpp", ".txt") and path.is_file():
                h.update(str(path.relative_to(ROOT)).encode())
                h.update(path.read_bytes())
    return h.hexdigest()


def build(name: str, coverage: bool = False) -> Path:
    """Compiles a target (or its coverage build) unless an up-to-date binary is there; returns the executable."""
    target = TARGETS[name]
    out_dir = BUILD / name
    out_dir.mkdir(parents=True, exist_ok=True)
    exe = out_dir / (f"{name}_cov" if coverage else name)
    command = _command(target, exe, coverage)
    digest = _inputs_digest(command)
    stamp = exe.with_suffix(".digest")
    if exe.exists() and stamp.exists() and stamp.read_text() == digest:
        return exe
    result = subprocess.run(command, cwd=ROOT, capture_output=True, text=True)
    if result.returncode != 0:
        raise FuzzError(f"building {name} failed:\n{' '.join(command)}\n{result.stdout}{result.stderr}")
    stamp.write_text(digest)
    return exe


def build_all(names: list[str], coverage: bool = False, jobs: int = 2) -> dict[str, Path]:
    """Builds several targets, jobs compilers at a time; returns their executables by name."""
    with ThreadPoolExecutor(max_workers=jobs) as pool:
        return dict(zip(names, pool.map(lambda n: build(n, coverage), names)))


def seed_inputs(name: str) -> list[Path]:
    """The committed inputs of a target: its seed corpus and its regression inputs."""
    folder = TARGETS[name].folder
    return sorted(
        p for sub in ("corpus", "regressions") if (folder / sub).is_dir() for p in (folder / sub).iterdir() if p.is_file()
    )


def _dict_args(name: str) -> list[str]:
    path = TARGETS[name].folder / f"{name}.dict"
    return [f"-dict={path}"] if path.exists() else []


def replay(name: str, exe: Path | None = None) -> subprocess.CompletedProcess:
    """Runs every committed input of a target once (libFuzzer executes files given as arguments)."""
    exe = exe or build(name)
    return subprocess.run([str(exe), f"-timeout={TIMEOUT_S}", *map(str, seed_inputs(name))], capture_output=True, text=True)


@dataclass
class FuzzResult:
    """What one fuzzing run of a target reported."""

    name: str
    returncode: int
    executions: int = 0
    exec_per_s: int = 0
    cov: int = 0  # libFuzzer's covered edges (inline 8-bit counters) at the end
    ft: int = 0  # ... features (edges with hit-count buckets, and more)
    corpus_units: int = 0
    crashes: list[Path] = field(default_factory=list)
    line_coverage: tuple[int, int] | None = None  # firmware/lib lines covered, lines total
    log: str = ""


_STATUS = re.compile(r"^#(\d+)\s+\w+\s+cov: (\d+) ft: (\d+) corp: (\d+)/", re.M)
_ARTIFACT = re.compile(r"Test unit written to (\S+)")


def parse_log(name: str, returncode: int, log: str) -> FuzzResult:
    """The figures of a libFuzzer run from its output (-print_final_stats=1)."""
    r = FuzzResult(name, returncode, log=log)
    stats = dict(re.findall(r"^stat::(\w+):\s+(\d+)", log, re.M))
    r.executions = int(stats.get("number_of_executed_units", 0))
    r.exec_per_s = int(stats.get("average_exec_per_sec", 0))
    statuses = _STATUS.findall(log)
    if statuses:
        _, cov, ft, corp = statuses[-1]
        r.cov, r.ft, r.corpus_units = int(cov), int(ft), int(corp)
    r.crashes = [Path(p) for p in _ARTIFACT.findall(log)]
    return r


def fuzz(
    name: str, seconds: int | None = None, runs: int | None = None, seed: int = 1, fresh: bool = False, work: Path | None = None
) -> FuzzResult:
    """Fuzzes a target for a time or a number of runs, from its committed inputs and its work corpus."""
    exe = build(name)
    work = work or BUILD / name / "corpus"
    if fresh and work.exists():
        shutil.rmtree(work)
    work.mkdir(parents=True, exist_ok=True)
    crashes = work.parent / "crashes"
    crashes.mkdir(parents=True, exist_ok=True)
    limits = [f"-max_total_time={seconds}"] if seconds is not None else []
    limits += [f"-runs={runs}"] if runs is not None else []
    folder = TARGETS[name].folder
    seeds = [str(folder / sub) for sub in ("corpus", "regressions") if (folder / sub).is_dir()]
    max_len = TARGETS[name].max_len
    limits += [f"-max_len={max_len}"] if max_len else []
    command = [
        str(exe),
        *limits,
        f"-seed={seed}",
        f"-timeout={TIMEOUT_S}",
        "-print_final_stats=1",
        f"-artifact_prefix={crashes}/",
        *_dict_args(name),
        str(work),
        *seeds,
    ]
    result = subprocess.run(command, capture_output=True, text=True)
    return parse_log(name, result.returncode, result.stdout + result.stderr)


def line_coverage(name: str, corpus: list[Path]) -> tuple[int, int]:
    """Lines of the target's firmware/lib sources (Target.measured) covered by running every input of the corpus
    folders once (llvm-cov)."""
    exe = build(name, coverage=True)
    out_dir = BUILD / name
    raw = out_dir / "cov.profraw"
    data = out_dir / "cov.profdata"
    env = {**os.environ, "LLVM_PROFILE_FILE": str(raw)}
    subprocess.run([str(exe), "-runs=0", f"-timeout={TIMEOUT_S}", *map(str, corpus)], env=env, capture_output=True, check=True)
    subprocess.run([tool("llvm-profdata"), "merge", "-sparse", str(raw), "-o", str(data)], check=True)
    export = subprocess.run(
        [tool("llvm-cov"), "export", "-summary-only", f"-instr-profile={data}", str(exe)],
        capture_output=True,
        text=True,
        check=True,
    )
    covered = total = 0
    measured = TARGETS[name].measured or ("*",)
    for f in json.loads(export.stdout)["data"][0]["files"]:
        path = Path(f["filename"]).resolve()
        if path.is_relative_to(LIB) and any(path.relative_to(LIB).match(m) for m in measured):
            covered += f["summary"]["lines"]["covered"]
            total += f["summary"]["lines"]["count"]
    return covered, total


def report(results: list[FuzzResult]) -> str:
    """A table of the runs' figures."""
    lines = [
        f"{'target':<14} {'executions':>11} {'exec/s':>8} {'cov':>6} {'ft':>6} {'corpus':>7} {'lib lines covered':>22}  crashes"
    ]
    for r in results:
        lc = "-"
        if r.line_coverage:
            covered, total = r.line_coverage
            lc = f"{covered}/{total} ({100.0 * covered / total:.1f}%)" if total else "0/0"
        crashes = ", ".join(str(p) for p in r.crashes) if r.crashes else ("0" if r.returncode == 0 else f"exit {r.returncode}")
        lines.append(
            f"{r.name:<14} {r.executions:>11} {r.exec_per_s:>8} {r.cov:>6} {r.ft:>6} {r.corpus_units:>7} {lc:>22}  {crashes}"
        )
    return "\n".join(lines)


def _names(args_targets: list[str]) -> list[str]:
    unknown = [t for t in args_targets if t not in TARGETS]
    if unknown:
        raise SystemExit(f"unknown fuzz target(s) {unknown}; known: {', '.join(TARGETS)}")
    return args_targets or list(TARGETS)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    run_p = sub.add_parser("run", help="fuzz each target for a time, then report")
    run_p.add_argument("--seconds", type=int, default=60, help="per target (default 60)")
    run_p.add_argument("--fresh", action="store_true", help="start from the committed inputs only")
    run_p.add_argument("--no-coverage", action="store_true", help="skip the llvm-cov line coverage")
    run_p.add_argument("targets", nargs="*")
    for cmd in ("replay", "build"):
        sub.add_parser(cmd).add_argument("targets", nargs="*")
    args = parser.parse_args(argv)
    names = _names(args.targets)
    try:
        if args.command == "build":
            for exe in build_all(names).values():
                print(exe)
            return 0
        if args.command == "replay":
            failed = 0
            for name in names:
                r = replay(name)
                print(f"{name}: {len(seed_inputs(name))} inputs, {'ok' if r.returncode == 0 else 'FAILED'}")
                if r.returncode != 0:
                    print(r.stdout + r.stderr)
                    failed = 1
            return failed
        build_all(names)
        if not args.no_coverage:
            build_all(names, coverage=True)
        results = []
        for name in names:
            print(f"fuzzing {name} for {args.seconds} s ...", flush=True)
            r = fuzz(name, seconds=args.seconds, fresh=args.fresh)
            if not args.no_coverage:
                folder = TARGETS[name].folder
                corpus = [BUILD / name / "corpus", *(folder / s for s in ("corpus", "regressions") if (folder / s).is_dir())]
                r.line_coverage = line_coverage(name, corpus)
            results.append(r)
            if r.returncode != 0:
                print(r.log[-4000:])
        print(report(results))
        return 0 if all(r.returncode == 0 for r in results) else 1
    except FuzzError as exc:
        print(f"fuzz: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
