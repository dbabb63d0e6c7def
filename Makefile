# `make test` and `make demo` bootstrap .venv themselves on a fresh clone: nothing else to do first.
# They install the exact versions of requirements.lock (the suite passed with them), then this
# package without dependencies, byte-compile it (the editable tree gets its .pyc files even where
# PYTHONDONTWRITEBYTECODE is set), and build the compiled kernels: the ahead-of-time extension
# module every command loads without numba (humrep_lab/_aot/, about 50-95 s; it needs a C
# compiler: without one this is a warning and commands run the JIT kernels) and numba's JIT
# cache for the fallback (about 10-40 s). The install is redone when pyproject.toml or the lock
# changes, the kernels when a kernel source changes or their build is gone. `make lock`
# regenerates the lock.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
# every module defining kernels (@kernel), and the build: what the AOT module is hashed from
KERNEL_SOURCES := humrep_lab/kernels.py humrep_lab/kernels_build.py \
                  $(shell grep -rl --include='*.py' '^@kernel' humrep_lab)
KERNELS := humrep_lab/_aot/.built

.PHONY: test demo lint bench lock clean

$(STAMP): pyproject.toml requirements.lock
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q -r requirements.lock
	$(PY) -m pip install -q --no-deps -e .
	$(PY) -m compileall -q humrep_lab instruments
	touch $(STAMP)

# the ahead-of-time kernels (skipped when the module of these sources exists) + the JIT cache
$(KERNELS): $(STAMP) $(KERNEL_SOURCES)
	$(PY) -m humrep_lab.kernels
	$(PY) -m compileall -q humrep_lab instruments
	touch $(KERNELS)

# the suite runs on the ahead-of-time kernels the step above built (if the build failed, on the
# JIT ones, and the summary lists the skipped AOT tests); JIT-path tests ask for it themselves
test: $(KERNELS)
	$(PY) -m ruff check .
	$(PY) -m pytest -q -n 2 --dist loadfile --doctest-modules humrep_lab instruments tests

demo: $(KERNELS)
	$(VENV)/bin/humrep demo

lint: $(STAMP)
	$(PY) -m ruff check .

# the bench extra (opencv) on top, kept to the locked versions of everything else
bench: $(KERNELS)
	$(PY) -m pip install -q -c requirements.lock -e '.[bench]'
	for f in benchmarks/bench_*.py; do $(PY) $$f || exit 1; done

lock: $(STAMP)
	$(PY) tools/lock.py > requirements.lock.new && mv requirements.lock.new requirements.lock

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache .hypothesis humrep_lab/_aot
