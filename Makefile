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

.PHONY: setup demo test test-ros lint bench clean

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

# ROS 1 from Debian's packages (Debian 12 / Ubuntu): a real rosmaster for the live node tests
ROS1_DEBS  ?= ros-core python3-rospy python3-actionlib python3-move-base-msgs python3-nav-msgs \
              python3-geometry-msgs python3-tf2-ros python3-tf2-msgs python3-std-msgs python3-std-srvs
ROS1_CHECK := import shutil, sys; from frontier4d.robot.ros import import_rospy; import_rospy(); import actionlib, move_base_msgs.msg, tf2_ros, std_srvs.srv; sys.exit(shutil.which('rosmaster') is None)
SUDO       := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

# the ros-marked tests (live ROS 1 nodes, the closed loop); installs ROS 1 first when it is missing
test-ros: setup
	@$(PY) -c "$(ROS1_CHECK)" 2>/dev/null || { echo "test-ros: installing $(ROS1_DEBS)"; \
	  ($(SUDO) apt-get update -qq && $(SUDO) apt-get install -y -qq $(ROS1_DEBS)) || \
	  echo "test-ros: ROS 1 could not be installed here; the ros tests skip, saying why"; }
	$(PY) -m pytest -q -p no:cacheprovider -m ros tests/robot

lint: setup
	$(VENV)/bin/ruff check src tests
	$(VENV)/bin/ruff format --check src tests
	$(PY) docs/check_docs.py

bench: setup
	$(VENV)/bin/frontier4d bench sim --json
	$(VENV)/bin/frontier4d bench state --json

clean:
	rm -rf $(VENV) demo_out .pytest_cache
