# Two entry points (see README): `make demo` runs the main job, `make test` the whole suite.
# Each creates the pinned venv on first use.
PYTHON ?= python3.11
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
OUT ?= out
# DDS stays on loopback with a private domain and log dir for everything started from here.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export ROS_DOMAIN_ID ?= $(shell echo $$(( $$$$ % 80 + 20 )))
export ROS_LOG_DIR ?= $(shell mktemp -d /tmp/monopod-roslog.XXXXXX)

.PHONY: venv demo test bench clean

venv: $(STAMP)

$(STAMP): requirements.txt setup.py tools/tf2_msgs/build.sh tools/tf2_msgs/requirements-build.txt
	@command -v $(PYTHON) >/dev/null || { echo "need $(PYTHON) on PATH (Python 3.11)"; exit 2; }
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/pip install -q -r requirements.txt
	$(VENV)/bin/pip install -q --no-deps --no-build-isolation -e .
	tools/tf2_msgs/build.sh $(VENV)   # /tf's type: no tf2_msgs wheel on the index
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/monopod experiment fig4 --out $(OUT)

# pytest exits 5 when it collects nothing: a suite that runs no test is a failure here.
# Zombie FastDDS shared memory of killed processes goes first; live graphs keep theirs.
# The 20 slowest tests are listed: where the suite's time goes, in every CI log.
test: $(STAMP)
	@$(PY) -m monopod_bringup.shm; \
	$(PY) -m pytest -q --durations=20 test; rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "pytest collected no tests"; exit 1; fi; exit $$rc

bench: $(STAMP)
	for b in benchmarks/bench_*.py; do $(PY) $$b || exit 1; done

clean:
	rm -rf $(VENV) $(OUT)
