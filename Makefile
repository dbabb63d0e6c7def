# `make test` and `make demo` bootstrap .venv themselves on a fresh clone: nothing else to do first.
# They install the exact versions of requirements.lock (the suite passed with them), then this
# package without dependencies, and compile the numba kernels once (about 10-30 s); the install
# is redone when pyproject.toml or the lock changes. Regenerate the lock with `make lock`.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: test demo lint bench lock clean

$(STAMP): pyproject.toml requirements.lock
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q -r requirements.lock
	$(PY) -m pip install -q --no-deps -e .
	$(PY) -m humrep_lab.kernels
	touch $(STAMP)

test: $(STAMP)
	$(PY) -m ruff check .
	$(PY) -m pytest -q -n 2 --dist loadfile --doctest-modules humrep_lab instruments tests

demo: $(STAMP)
	$(VENV)/bin/humrep demo

lint: $(STAMP)
	$(PY) -m ruff check .

# the bench extra (opencv) on top, kept to the locked versions of everything else
bench: $(STAMP)
	$(PY) -m pip install -q -c requirements.lock -e '.[bench]'
	for f in benchmarks/bench_*.py; do $(PY) $$f || exit 1; done

lock: $(STAMP)
	$(PY) tools/lock.py > requirements.lock.new && mv requirements.lock.new requirements.lock

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache .hypothesis
