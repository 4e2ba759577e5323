# Two commands do everything on a fresh machine (Debian, CPython 3.11):
#   make demo   - set up, then run the main job
#   make test   - set up, then run the whole test suite
# Set-up is incremental: a stamp file per stage, redone only when its inputs change.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
OUT    ?= out/demo

.PHONY: demo test setup clean
demo: setup
	$(VENV)/bin/traction demo --out $(OUT)

test: setup
	$(PY) -m pytest -q tests

setup: $(VENV)/.stamp-project

$(VENV)/.stamp-venv:
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip==26.3 setuptools==80.9.0 wheel==0.45.1
	touch $@

$(VENV)/.stamp-deps: $(VENV)/.stamp-venv config/requirements.txt
	$(PY) -m pip install --quiet -r config/requirements.txt
	touch $@

$(VENV)/.stamp-project: $(VENV)/.stamp-deps src/traction_control/setup.py src/traction_control/setup.cfg src/traction_control/package.xml
	$(PY) -m pip install --quiet --no-deps --no-build-isolation -e src/traction_control
	touch $@

clean:
	rm -rf $(VENV) build out
