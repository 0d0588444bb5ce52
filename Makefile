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
SPEED ?=
ROUGHNESS ?=
TRAFFIC ?=
RTF ?=
PYTEST_ARGS ?=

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
	@touch $@

demo: build
	$(RUN) python ros2_ws/scripts/demo.py --speed "$(SPEED)" --roughness "$(ROUGHNESS)" \
		--traffic "$(TRAFFIC)" --rtf "$(RTF)" --out out/demo

test: build
	$(RUN) python -m pytest -q $(PYTEST_ARGS)

reproduce: build
	$(RUN) python ros2_ws/scripts/reproduce.py --out out/reproduce

bench: build
	$(RUN) python tests/bench/run_all.py

lint: build
	$(RUN) python -m pytest -q -m linter src

clean:
	rm -rf ros2_ws/build ros2_ws/install ros2_ws/log out
