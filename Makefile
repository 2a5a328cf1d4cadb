# One-command set-up: `make demo` runs the main job, `make test` runs every test. Each creates .venv first.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp
# PlatformIO keeps its packages inside the repo, so offline builds never touch ~/.platformio.
export PLATFORMIO_CORE_DIR := $(CURDIR)/.pio-core
export PLATFORMIO_SETTING_ENABLE_TELEMETRY := No
export PLATFORMIO_SETTING_CHECK_PLATFORMIO_INTERVAL := 36500
export PLATFORMIO_DISABLE_PROGRESSBAR := true

.PHONY: setup debian firmware demo test bench fuzz soak generate check clean

$(STAMP): pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -c constraints.txt -e '.[dev,dask,firmware]'
	touch $(STAMP)

setup: $(STAMP) debian

# Debian's avr-gcc, Arduino core, simavr and test frameworks (apt-get, only what is missing).
debian:
	tools/setup_debian.sh

# Both boards' offline builds (.pio/build/<env>/firmware.elf) and the flash/RAM budget check.
firmware: $(STAMP) debian
	$(BIN)/python tools/platformio/install_offline_scons.py
	$(BIN)/pio run -e redboard_offline -e mega_offline
	$(BIN)/python tools/firmware_size.py

# The main job: the paper's 15-trial parameter study on the virtual landfish (both boards' firmware in the emulator,
# the plant, the logs downloaded and analysed), its report with the model beside it; resumable (run it again to go on).
# Exit status 3 (some trial failed) or 4 (some trial doubtful) from the study: it ran to its end, and the report says
# why; the fit still runs. The fit (the model driven by each trial's measured phi) uses the trials that are ok, says
# why it left the others out, and prints the plant's values beside its own.
demo: $(STAMP) firmware
	$(BIN)/landfish study --rig virtual --out out/demo/study || { rc=$$?; [ $$rc -eq 3 ] || [ $$rc -eq 4 ]; }
	$(BIN)/landfish fit out/demo/study --write-params out/demo/fitted_params.toml
	@echo "the study report is out/demo/study/report.html (and report.md)"

test: $(STAMP) firmware
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -q

# The firmware's parsers under libFuzzer with ASan and UBSan (firmware/fuzz, docs/fuzzing.md): each target for
# FUZZ_SECONDS, then per target executions, exec/s, coverage and crashes. FUZZ_TARGETS picks some (default all).
FUZZ_SECONDS ?= 60
FUZZ_TARGETS ?=
fuzz: $(STAMP) debian
	$(BIN)/python tools/fuzz.py run --seconds $(FUZZ_SECONDS) $(FUZZ_TARGETS)

# Every generated file from its source: the protocol headers and doc tables (the two specs), the model's right-hand
# side (the derivation), the --rig-set table in docs/trial.md, the fuzz seed corpora, the golden logs.
generate: $(STAMP)
	$(BIN)/python -m host.protocol_gen
	$(BIN)/python -m hil_sim.model.codegen
	$(BIN)/python -m hil_sim.rig.rig_set_doc
	$(BIN)/python tools/fuzz_seeds.py
	$(BIN)/python tools/logfmt_tool/sample_logs.py golden

# The quick checks (also .pre-commit-config.yaml): lint, formatting, and every generated file fresh.
check: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/python -m host.protocol_gen --check
	$(BIN)/python -m hil_sim.model.codegen --check
	$(BIN)/python -m hil_sim.rig.rig_set_doc --check
	$(BIN)/python tools/fuzz_seeds.py --check

# The logger's soak (benchmarks/soak.py): SOAK_MINUTES of emulated logging (default an hour) at 500 Hz with both IMUs
# every tick and the wheels turning, downloaded and checked: zero overruns, the CRC-32, the counts against the truth.
SOAK_MINUTES ?= 60
soak: $(STAMP) firmware
	$(BIN)/python benchmarks/soak.py --minutes $(SOAK_MINUTES)

bench: $(STAMP) firmware
	$(BIN)/python benchmarks/bench_sweep.py
	$(BIN)/python benchmarks/bench_drive.py
	$(BIN)/python benchmarks/bench_drive_limit.py
	$(BIN)/python benchmarks/bench_logger.py
	$(BIN)/python benchmarks/bench_landfish_rig.py --trial

clean:
	rm -rf $(VENV) out .pytest_cache .ruff_cache .pio .pio-core
