# Two entry points: `make demo` (the main job) and `make test` (the test suite).
# Each creates .venv if needed. The CPU build of PyTorch is installed first where no torch is
# present, so pip never pulls a multi-GB CUDA build; a user's own torch (e.g. CUDA) is kept.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
TORCH_CPU_VERSION ?= 2.13.0
PRESET ?= quick
SETTING ?= both
OUT ?= runs/$(SETTING)-$(PRESET)

.PHONY: install demo test bench lint clean

$(VENV)/.installed: pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -c "import torch" 2>/dev/null || $(PY) -m pip install -q torch==$(TORCH_CPU_VERSION) \
	  || $(PY) -m pip install -q torch==$(TORCH_CPU_VERSION) --index-url https://download.pytorch.org/whl/cpu
	$(PY) -m pip install -q -e ".[dev]"
	touch $@

install: $(VENV)/.installed

demo: install
	$(VENV)/bin/bocurriculum run --setting $(SETTING) --preset $(PRESET) --out $(OUT)

test: install
	$(PY) -m pytest -q

bench: install
	$(PY) benchmarks/bench_env.py

lint: install
	$(VENV)/bin/ruff check src tests benchmarks

clean:
	rm -rf $(VENV) build *.egg-info src/*.egg-info
