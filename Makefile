# Two entry points: `make demo` (the main job) and `make test` (the test suite).
# Each creates .venv if needed. Where no torch is present, torch itself is asked of the PyTorch
# CPU wheel index first (so pip never pulls a multi-GB CUDA build), then of the default index;
# its dependencies come from the default index. A torch already in .venv (e.g. a CUDA build
# the user installed) satisfies the second line and is kept. Everything else comes from
# requirements.lock, the exact versions docs/ was measured with; `make LOCK=` installs from
# pyproject's ranges instead (a library user's install), `make lock` rewrites the lock from
# the current .venv.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
TORCH_CPU_VERSION ?= 2.13.0
TORCH_INDEX ?= https://download.pytorch.org/whl/cpu
PRESET ?= quick
SETTING ?= both
OUT ?= runs/$(SETTING)-$(PRESET)
LOCK ?= requirements.lock

.PHONY: install demo test test-fast bench lint lock clean

$(VENV)/.installed: pyproject.toml $(LOCK)
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -c "import torch" 2>/dev/null \
	  || $(PY) -m pip install -q --no-deps --retries 0 --timeout 15 torch==$(TORCH_CPU_VERSION) \
	       --index-url $(TORCH_INDEX) \
	  || echo "the PyTorch CPU index did not answer: torch comes from the default index"
	$(PY) -m pip install -q torch==$(TORCH_CPU_VERSION)
	$(PY) -m pip install -q $(if $(LOCK),-r $(LOCK)) -e ".[dev]"
	touch $@

install: $(VENV)/.installed

demo: install
	$(VENV)/bin/bocurriculum run --setting $(SETTING) --preset $(PRESET) --out $(OUT)

test: install
	$(PY) -m pytest -q

test-fast: install
	$(PY) -m pytest -q -m "not slow" -n 2

bench: install
	$(PY) benchmarks/bench_env.py
	$(PY) benchmarks/bench_training.py
	$(PY) benchmarks/bench_executor.py

lint: install
	$(VENV)/bin/ruff check src tests benchmarks scripts
	$(PY) scripts/layers.py

lock: install
	{ sed -n '1,3p' requirements.lock; \
	  $(PY) -m pip freeze --exclude-editable | grep -iv '^torch=='; } > requirements.lock.new
	mv requirements.lock.new requirements.lock

clean:
	rm -rf $(VENV) build *.egg-info src/*.egg-info
