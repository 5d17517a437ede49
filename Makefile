# Two commands from nothing: `make demo` and `make test`. Every target sets up what it needs.
#
#   make setup   create .venv (Python 3.11), install the three packages in editable mode,
#                build the ROS interface packages of interfaces/ into it (interfaces/build.py)
#                and compile the numba kernels into their cache (python -m semantic_nav.warmup)
#   make test    lint (ruff, 99 columns) and run the test suite -- what CI runs
#   make demo    run the main job on the embedded default (see README.md)
#   make bench   run every benchmark under bench/ and print one table
#
# Installing is a no-op when nothing changed: the stamp file records the last install.

PYTHON ?= python3.11
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
BENCH_STAMP := $(VENV)/.installed-bench
IFACE_STAMP := $(VENV)/.installed-interfaces
IFACE_FILES := $(shell find interfaces -type f -not -path '*/__pycache__/*')
PACKAGES := semantic_perception semantic_nav object_boost
PKG_FILES := $(foreach p,$(PACKAGES),$(p)/setup.py $(p)/setup.cfg $(p)/package.xml)
WARM_STAMP := $(VENV)/.warm-kernels
# the modules with numba kernels: an edit recompiles them at the next setup, not in a demo
KERNEL_FILES := $(shell grep -rl --include='*.py' numba semantic_nav/semantic_nav object_boost/object_boost)

.PHONY: setup test lint demo bench clean

$(PY):
	@$(PYTHON) -c 'import sys; assert sys.version_info[:2] == (3, 11), \
		f"Python 3.11 is required, {sys.executable} is {sys.version.split()[0]}"'
	$(PYTHON) -m venv $(VENV)

$(STAMP): requirements.txt requirements-dev.txt $(PKG_FILES) | $(PY)
	$(PY) -m pip install --quiet --disable-pip-version-check -r requirements-dev.txt
	$(PY) -m pip install --quiet --disable-pip-version-check --no-build-isolation --no-deps \
		--config-settings editable_mode=compat \
		$(foreach p,$(PACKAGES),-e ./$(p))
	@touch $(STAMP)

$(BENCH_STAMP): requirements-bench.txt $(STAMP) $(IFACE_STAMP)
	$(PY) -m pip install --quiet --disable-pip-version-check -r requirements-bench.txt
	@touch $(BENCH_STAMP)

# interfaces/build.py rebuilds only the packages whose files changed; a failed build stops here
# with the first error of its log
$(IFACE_STAMP): requirements-interfaces.txt $(IFACE_FILES) $(STAMP)
	$(PY) -m pip install --quiet --disable-pip-version-check -r requirements-interfaces.txt
	$(PY) interfaces/build.py --prefix $(VENV)
	@touch $(IFACE_STAMP)

# numba compiles each kernel once into its on-disk cache (__pycache__): do it here, so that the
# first demo, replay or plan after setup loads machine code instead of compiling for a minute
$(WARM_STAMP): $(KERNEL_FILES) $(STAMP) $(IFACE_STAMP)
	$(PY) -m semantic_nav.warmup
	@touch $(WARM_STAMP)

setup: $(STAMP) $(IFACE_STAMP) $(WARM_STAMP)

lint: setup
	$(VENV)/bin/ruff check .

test: setup
	$(VENV)/bin/ruff check .
	$(PY) -m pytest

demo: setup
	$(VENV)/bin/semantic-nav demo --out demo_out

bench: $(BENCH_STAMP)
	$(PY) bench/run_all.py

clean:
	rm -rf $(VENV) build install log .pytest_cache .ruff_cache
	find . -name __pycache__ -type d -prune -exec rm -rf {} +
	find . -name '*.egg-info' -type d -prune -exec rm -rf {} +
