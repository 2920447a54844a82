# Two entry points for a newcomer: `make demo` (the main job) and `make test`.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.jaxcilia-installed
BENCH_STAMP := $(VENV)/.jaxcilia-bench-installed
DEMO_DIR ?= demo_out
JOBS ?= 2

.PHONY: install demo test bench browser

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[test]"
	touch $(STAMP)

$(BENCH_STAMP): $(STAMP)
	$(PY) -m pip install --quiet -e ".[test,bench]"
	touch $(BENCH_STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/jaxcilia demo -o $(DEMO_DIR) --force

# The headless browser of tests/test_report_browser.py (Debian's chromium and chromium-driver),
# installed where this runs as root with apt-get; quietly nothing elsewhere (the test then skips).
browser:
	@if ! command -v chromedriver >/dev/null 2>&1 && [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
		echo "installing chromium and chromium-driver for tests/test_report_browser.py"; \
		(apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium chromium-driver) \
			>/dev/null 2>&1 || echo "could not install chromium; tests/test_report_browser.py will skip"; \
	fi

test: $(STAMP) browser
	$(PY) -m pytest -n $(JOBS) --dist loadfile -q --durations=15

# `make bench`: every benchmark at a short setting, each printing its ratio to its peer where it
# has one (tidynamics, NumPy, PyMC, LAMMPS). The full settings are each script's own defaults:
# run it without arguments (or see its docstring), e.g. `$(PY) benchmarks/msd.py`.
BENCH_SHORT := \
	"msd.py --repeats 3 --batch 16" \
	"langevin.py --paths 256 --steps 20000" \
	"inference.py fit --warmup 200 --samples 200 --seeds 2 --cores-only" \
	"inference.py report --repeats 1" \
	"lab_day.py" \
	"calibration.py --quick --sbc-draws 20 --cohorts 1 --n-per-group 10 --tag short" \
	"design.py validate --cohorts 1 --chains 2 --warmup 200 --samples 200 --designs 6" \
	"design.py calibrate --axes 20" \
	"design.py map" \
	"design.py sequential --campaigns 2" \
	"multiprocess.py --cohorts 2 --processes 1 2 --n-per-group 5" \
	"cohort_scale.py --sizes 100 1000 --warmup 50 --samples 50" \
	"dpd.py validate --box 5 --steps 2000" \
	"dpd.py speed --sizes 3000 --steps 50 --skins 0.3 --lammps-skins 0.05 0.3" \
	"dpd.py viscosity --box 4 --steps 2000 --nemd-steps 2000 --blocks 4" \
	"dpd.py transport --box 4 --steps 2000 --blocks 4 --nemd-boxes 4 5 --nemd-steps 1000 --peer-steps 4000 --peer-blocks 4" \
	"dpd_cilium_sweep.py bundle --samples 2000" \
	"dpd_cilium_sweep.py water --samples 300" \
	"dpd_cilium_sweep.py sweep -o benchmarks/out/dpd_sweep_short --lengths 2 7 --samples 300" \
	"lammps_cilium.py validate --samples-jax 2000 --samples-lammps 8000" \
	"lammps_cilium.py scale --steps 100 --skins 0.2 --skins-lammps 0.2" \
	"lammps_cilium.py water --samples-jax 150 --samples-lammps 500" \
	"lammps_cilium.py areas --samples 300" \
	"basal_drive.py --cg-steps 4000" \
	"basal_body.py exact --frictions 1 1000 --masses 10 --couplings 0.01 --lengths 2 7" \
	"basal_body.py sim --samples 100 --lengths 2 7 --every 50" \
	"cli_startup.py --repeats 3" \
	"spectral.py --chains 2 --warmup 100 --samples 100 --duration-s 5"

bench: $(BENCH_STAMP)
	@for b in $(BENCH_SHORT); do \
		echo "== benchmarks/$$b"; start=$$(date +%s); \
		$(PY) benchmarks/$$b || exit 1; \
		echo "-- $$(( $$(date +%s) - start )) s"; \
	done
