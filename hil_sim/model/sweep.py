"""Parameter sweeps over tail frequency x amplitude: in parallel on local cores or on a dask.distributed cluster."""

from __future__ import annotations

import dataclasses
import math
import os
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import as_completed

from tqdm import tqdm

from hil_sim.errors import InputError, LandfishError
from hil_sim.model.phi_input import SinePhi
from hil_sim.model.simulate import simulate
from hil_sim.model.steady_state import DEFAULT_WINDOW_S, check_window, steady_state_velocity
from hil_sim.params import Params
from hil_sim.workers import worker_pool

PAPER_FREQS_HZ = (1.0, 1.5, 2.0)
PAPER_AMPS_DEG = (15.0, 20.0, 25.0, 30.0, 35.0)
DEFAULT_DURATION_S = 45.0
CHUNKS_PER_WORKER = 8
LONG_SWEEP_S = 60.0  # a sweep estimated to take longer says so before it starts (run_sweep note)


@dataclasses.dataclass(frozen=True)
class SweepRow:
    """One trial of a sweep; the first four fields are the CSV's required columns."""

    freq_hz: float
    amp_deg: float
    v_ss_m_s: float
    steady: bool
    n_periods: int
    v_first_half_m_s: float
    v_second_half_m_s: float


@dataclasses.dataclass(frozen=True)
class SweepSpec:
    """What every trial of a sweep shares."""

    params: Params
    duration_s: float = DEFAULT_DURATION_S
    window_s: tuple[float, float] = DEFAULT_WINDOW_S
    beta_rad: float = 0.0
    ramp_s: float = 0.0


def run_trial(spec: SweepSpec, freq_hz: float, amp_deg: float) -> SweepRow:
    """Simulate one trial from rest and return its steady-state velocity."""
    phi = SinePhi(math.radians(amp_deg), freq_hz, spec.beta_rad, spec.ramp_s)
    run = simulate(spec.params, phi, spec.duration_s)
    ss = steady_state_velocity(run.t_s, run.x_m, phi.period_s, spec.window_s, xdot_m_s=run.xdot_m_s)
    return SweepRow(freq_hz, amp_deg, ss.v_ss_m_s, ss.steady, ss.n_periods, ss.v_first_half_m_s, ss.v_second_half_m_s)


def _run_chunk(spec: SweepSpec, trials: list[tuple[float, float]]) -> list[SweepRow]:
    """Run a list of (freq, amp) trials in one worker."""
    return [run_trial(spec, f, a) for f, a in trials]


def validate_grid(spec: SweepSpec, freqs_hz: Sequence[float], amps_deg: Sequence[float]) -> list[tuple[float, float]]:
    """Check the grid and window before any work starts; return the trials in (freq, amp) order."""
    if len(freqs_hz) == 0 or len(amps_deg) == 0:
        raise InputError("empty grid: give at least one frequency and one amplitude")
    for f in freqs_hz:
        if not (math.isfinite(f) and f > 0):
            raise InputError(f"frequency must be > 0 Hz, not {f:g}")
    for a in amps_deg:
        if not (math.isfinite(a) and 0 <= abs(a) < 90):
            raise InputError(f"amplitude must be between 0 and 90 deg, not {a:g}")
    check_window(spec.window_s, spec.duration_s, 1.0 / min(freqs_hz))
    return [(float(f), float(a)) for f in freqs_hz for a in amps_deg]


def _chunks(trials: list, n_chunks: int) -> list[list]:
    """Split trials into at most n_chunks contiguous pieces of near-equal size."""
    size = max(1, math.ceil(len(trials) / max(1, n_chunks)))
    return [trials[i : i + size] for i in range(0, len(trials), size)]


def _local_results(spec, chunks: list[list], workers: int, run_chunk=_run_chunk) -> Iterator[list]:
    """Chunks' results as they finish, from a pool of forked processes (inline for one worker)."""
    if workers <= 1:
        for chunk in chunks:
            yield run_chunk(spec, chunk)
        return
    with worker_pool(workers, "fork") as pool:  # its workers end with this process, and at once on Ctrl-C
        futures = [pool.submit(run_chunk, spec, chunk) for chunk in chunks]
        for future in as_completed(futures):
            yield future.result()


def _dask_results(spec, chunks: list[list], address: str, run_chunk=_run_chunk) -> Iterator[list]:
    """Chunks' results as they finish on a dask.distributed cluster."""
    try:
        from distributed import Client
        from distributed import as_completed as dask_completed
    except ImportError:
        raise LandfishError("--scheduler needs dask.distributed: pip install 'landfish[dask]'") from None
    try:
        client = Client(address, timeout="15s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise LandfishError(f"cannot reach the dask scheduler at {address}: {exc}") from None
    try:
        futures = client.map(run_chunk, [spec] * len(chunks), chunks, pure=False)
        for future in dask_completed(futures):
            yield future.result()
    finally:
        client.close()


def parallel_map(
    run_chunk, spec, trials: list, workers: int | None = None, scheduler: str | None = None, progress: bool | None = None
) -> list:
    """run_chunk(spec, chunk) -> list of results, over `trials` in chunks: on local forked processes (default:
    all cores) or a dask.distributed scheduler, with the same chunking and progress bar as run_sweep.
    The results come in the order the chunks finish. Compile (run one trial) before calling it, so
    forked workers inherit the machine code."""
    if workers is None:
        workers = os.cpu_count() or 1
    if workers < 1:
        raise InputError(f"--workers must be at least 1, not {workers}")
    if scheduler:
        results = _dask_results(spec, _chunks(trials, 4 * CHUNKS_PER_WORKER), scheduler, run_chunk)
    else:
        results = _local_results(spec, _chunks(trials, workers * CHUNKS_PER_WORKER), min(workers, len(trials)), run_chunk)
    out: list = []
    with tqdm(total=len(trials), unit="trial", desc="sweep", disable=None if progress is None else not progress) as bar:
        for chunk in results:
            out.extend(chunk)
            bar.update(len(chunk))
    return out


def run_sweep(
    spec: SweepSpec,
    freqs_hz: Sequence[float] = PAPER_FREQS_HZ,
    amps_deg: Sequence[float] = PAPER_AMPS_DEG,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool | None = None,
    note: Callable[[str], None] | None = None,
) -> list[SweepRow]:
    """Every (frequency, amplitude) trial, sorted by frequency then amplitude.

    workers: local processes (default: all cores); scheduler: a dask.distributed address instead.
    progress: a progress bar on stderr (None: only when stderr is a terminal). note(text): told, before a sweep
    estimated to take more than LONG_SWEEP_S starts, how many trials and about how long (timed on one trial here).
    """
    trials = validate_grid(spec, freqs_hz, amps_deg)
    if workers is None:
        workers = os.cpu_count() or 1
    if workers < 1:
        raise InputError(f"--workers must be at least 1, not {workers}")
    # Compile (or load from cache) in this process first, so forked workers inherit the machine code; then time one.
    run_trial(dataclasses.replace(spec, duration_s=spec.window_s[1]), trials[0][0], trials[0][1])
    started = time.perf_counter()
    run_trial(spec, trials[0][0], trials[0][1])
    each_s = time.perf_counter() - started
    estimate_s = each_s * len(trials) / (1 if scheduler else min(workers, len(trials)))
    if note is not None and estimate_s > LONG_SWEEP_S:
        where = "on the cluster" if scheduler else f"on {min(workers, len(trials))} worker(s)"
        note(
            f"sweeping {len(trials):,} trials {where}: about {_duration_text(estimate_s)} "
            f"(one trial took {each_s:.2f} s here); Ctrl-C stops it"
        )
    rows = parallel_map(_run_chunk, spec, trials, workers=workers, scheduler=scheduler, progress=progress)
    return sorted(rows, key=lambda row: (row.freq_hz, row.amp_deg))


def _duration_text(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"
