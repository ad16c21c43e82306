# frontier4d: two commands do everything (see README "Quickstart").
#   make demo   set up .venv and explore the built-in generated map, writing demo_out/
#   make test   set up .venv and run the default test suite
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
# PyTorch, pinned (this machine's index gives the CPU build; plain PyPI on Linux gives the CUDA one):
# override e.g. `make TORCH_SPEC="torch==2.13.0 --index-url https://download.pytorch.org/whl/cpu"`.
TORCH_SPEC ?= torch==2.13.0
# Optional extras to install with the package, e.g. `make setup EXTRAS=dev,ray` (Ray: evaluate --ray).
EXTRAS ?= dev

.PHONY: setup demo test lint bench clean

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet $(TORCH_SPEC)
	$(PY) -m pip install --quiet -e ".[$(EXTRAS)]"
	touch $@

setup: $(VENV)/.installed

demo: setup
	$(VENV)/bin/frontier4d demo --out demo_out

test: setup
	$(PY) -m pytest -q

lint: setup
	$(VENV)/bin/ruff check src tests
	$(VENV)/bin/ruff format --check src tests

bench: setup
	$(VENV)/bin/frontier4d bench sim --json
	$(VENV)/bin/frontier4d bench state --json

clean:
	rm -rf $(VENV) demo_out .pytest_cache
