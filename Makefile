# rotcli: two commands do all the set-up (README "Development"):
#   make demo   create .venv from the lock, install rotcli, show it working on a sample mesh
#   make test   the same .venv and the glTF-Validator, run make lint and the whole suite
# and the rest of CI (.ci/run), each alone:
#   make test-newest   Python 3.13, the newest versions pyproject.toml's ranges allow (a subset)
#   make test-lowest   Python 3.10, uv --resolution lowest-direct (the same subset)
#   make test-wheel    build the wheel, install it into a fresh venv, run it outside the checkout
#   make lock          regenerate requirements/lock.txt (newest versions the ranges allow)
#   make lint          ruff (lint and format) and mypy, as configured in pyproject.toml (tools from the lock)
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
ROTCLI := $(VENV)/bin/rotcli
UV     ?= $(VENV)/bin/uv
OUT    ?= build/demo
# Every run-time, test, dask and lint requirement pinned with hashes; one universal file for
# Python 3.10-3.13 (markers pick each Python's versions). On 3.12+ it holds a newer PyOpenGL
# than pyrender's pin (requirements/overrides.txt), so pip installs it with --no-deps.
LOCK   := requirements/lock.txt
# `make lock LOCK_FLAGS=` keeps the current pins where they still fit the ranges
LOCK_FLAGS ?= --upgrade

.PHONY: demo test lint test-newest test-lowest test-wheel lock bench fuzz clean

FUZZ_SECONDS ?= 600

# editable_mode=compat: a plain path entry instead of setuptools' import hook,
# which cost every rotcli start 10 ms that an installed rotcli does not pay
# (falls back to the default mode on a setuptools that has dropped compat)
EDITABLE := --config-settings editable_mode=compat
$(VENV)/.installed: pyproject.toml $(LOCK)
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q --require-hashes --no-deps -r $(LOCK)  # no-deps: the lock is the whole set
	$(PY) -m pip install -q --no-deps -e . $(EDITABLE) 2>/dev/null || $(PY) -m pip install -q --no-deps -e .
	$(PY) -m compileall -q rotcli  # bytecode, as pip writes it for an installed package
	touch $@

# the lock holds the test extras too: the one install above serves demo and test
$(VENV)/.test-installed: $(VENV)/.installed
	touch $@

node_modules/.installed: package.json package-lock.json
	npm ci --no-audit --no-fund --loglevel=error
	touch $@

demo: $(VENV)/.installed
	$(ROTCLI) matrix y:90
	$(ROTCLI) explain axis:0,1,0:90
	$(ROTCLI) apply sample_meshes/bracket.obj -r zup-to-yup -o $(OUT)/bracket-yup.obj --check
	$(ROTCLI) render sample_meshes/bracket_zup.stl -r zup-to-yup -o $(OUT)/bracket-before-after.png
	@echo "wrote $(OUT)/bracket-yup.obj (with its .mtl and texture) and $(OUT)/bracket-before-after.png"

test: $(VENV)/.test-installed node_modules/.installed lint
	$(PY) -m pytest -q -n 2 --dist loadgroup

test-newest test-lowest test-wheel: $(VENV)/.installed node_modules/.installed
	UV=$(UV) bash .ci/dependency_sets.sh $(@:test-%=%)

lock: $(VENV)/.installed
	$(UV) pip compile --quiet --universal --python-version 3.10 --generate-hashes --extra test --extra lint \
	    --override requirements/overrides.txt --custom-compile-command 'make lock' $(LOCK_FLAGS) \
	    pyproject.toml -o $(LOCK)

# mypy --strict on the public API and the core (the modules they import are checked by the plain mypy run,
# under the project's own settings: pyproject.toml)
lint: $(VENV)/.installed
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/mypy
	$(VENV)/bin/mypy --strict --follow-imports=silent --no-warn-unused-configs rotcli/api.py rotcli/core rotcli/errors.py rotcli/records.py

bench: $(VENV)/.test-installed
	$(PY) benchmarks/bench_startup.py
	$(PY) benchmarks/bench_render.py
	$(PY) benchmarks/bench_apply.py $(BENCH_ARGS)
	$(PY) benchmarks/bench_cluster.py

fuzz: $(VENV)/.test-installed
	$(PY) fuzz/run_fuzz.py --seconds $(FUZZ_SECONDS)

clean:
	rm -rf $(VENV) .venv-newest .venv-lowest .venv-wheel node_modules build .pytest_cache
