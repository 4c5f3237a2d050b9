# rotcli: two commands do all the set-up (README "Development"):
#   make demo   create .venv, install rotcli, show it working on a sample mesh
#   make test   install the test extras and the glTF-Validator, run the whole suite
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
ROTCLI := $(VENV)/bin/rotcli
OUT    ?= build/demo

.PHONY: demo test bench fuzz clean

FUZZ_SECONDS ?= 600

# editable_mode=compat: a plain path entry instead of setuptools' import hook,
# which cost every rotcli start 10 ms that an installed rotcli does not pay
# (falls back to the default mode on a setuptools that has dropped compat)
EDITABLE := --config-settings editable_mode=compat
$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e . $(EDITABLE) 2>/dev/null || $(PY) -m pip install -q -e .
	$(PY) -m compileall -q rotcli  # bytecode, as pip writes it for an installed package
	touch $@

$(VENV)/.test-installed: $(VENV)/.installed pyproject.toml
	$(PY) -m pip install -q -e '.[test]' $(EDITABLE) 2>/dev/null || $(PY) -m pip install -q -e '.[test]'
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

test: $(VENV)/.test-installed node_modules/.installed
	$(PY) -m pytest -q -n 2 --dist loadgroup

bench: $(VENV)/.test-installed
	$(PY) benchmarks/bench_startup.py
	$(PY) benchmarks/bench_render.py
	$(PY) benchmarks/bench_apply.py $(BENCH_ARGS)
	$(PY) benchmarks/bench_cluster.py

fuzz: $(VENV)/.test-installed
	$(PY) fuzz/run_fuzz.py --seconds $(FUZZ_SECONDS)

clean:
	rm -rf $(VENV) node_modules build .pytest_cache
