# Drive-by bridge modal identification on ROS 2 Jazzy.
# Every target bootstraps what it needs: a .venv from requirements.txt, then colcon build.
SHELL := /bin/bash
.SHELLFLAGS := -eo pipefail -c
PYTHON ?= python3
VENV := .venv
STAMP := $(VENV)/.requirements-installed
RUN := ros2_ws/run.sh
BUILD_STAMP := ros2_ws/install/.built
SOURCES := $(shell find src -type f \( -name '*.py' -o -name '*.yaml' -o -name '*.xml' -o -name '*.cfg' \) -not -path '*/__pycache__/*' 2>/dev/null)

# demo options (see README): SPEED=m/s ROUGHNESS=none|A..H TRAFFIC=1 RTF=real-time factor
# SENSOR=seismic|mems VEHICLE=paper|van|truck JOINTS=0|1
SPEED ?=
ROUGHNESS ?=
TRAFFIC ?=
RTF ?=
SENSOR ?=
VEHICLE ?=
JOINTS ?=
PYTEST_ARGS ?=
# test workers (pytest-xdist, one DDS domain each); 1 = in this process
JOBS ?= 2

.PHONY: all venv build demo test reproduce bench lint clean

all: build

venv: $(STAMP)

$(STAMP): requirements.txt
	@test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install -q --upgrade "pip>=23"
	$(VENV)/bin/python -m pip install -q -r requirements.txt
	@touch $@

build: $(BUILD_STAMP)

$(BUILD_STAMP): $(STAMP) $(SOURCES)
	@mkdir -p ros2_ws/log
	@echo 'colcon build (log: ros2_ws/log/colcon-build.txt)'
	@cd ros2_ws && flock .build.lock ./run.sh colcon build --symlink-install \
		--event-handlers console_direct- > log/colcon-build.txt 2>&1 \
		|| { tail -n 40 log/colcon-build.txt; exit 1; }
	@# compile every numba kernel now (cache: ros2_ws/build/numba_cache), not in the first drive
	$(RUN) python ros2_ws/scripts/warm_numba.py
	@touch $@

demo: build
	$(RUN) python ros2_ws/scripts/demo.py --speed "$(SPEED)" --roughness "$(ROUGHNESS)" \
		--traffic "$(TRAFFIC)" --rtf "$(RTF)" --sensor "$(SENSOR)" --vehicle "$(VEHICLE)" \
		--joints "$(JOINTS)" --out out/demo

# JOBS workers (pytest-xdist), DDS tests in one group; pytest's exit code (5: no test) is kept
test: build
	$(RUN) python -m pytest -q $(if $(filter-out 1,$(JOBS)),-n $(JOBS) --dist loadgroup) \
		--durations=15 $(PYTEST_ARGS)

reproduce: build
	$(RUN) python ros2_ws/scripts/reproduce.py --out out/reproduce

bench: build
	$(RUN) python tests/bench/run_all.py

lint: build
	$(RUN) python -m pytest -q -m linter src

clean:
	rm -rf ros2_ws/build ros2_ws/install ros2_ws/log out
