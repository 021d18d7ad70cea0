# o2o-afford-ros: `make setup`, `make test`, `make demo` (README.md).
SHELL := /bin/bash
VENV  ?= .venv
PY    := $(VENV)/bin/python

# All ROS traffic stays on this machine: loopback discovery only (docs/architecture.md).
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export RAY_USAGE_STATS_ENABLED := 0
# Larger Fast DDS shared-memory segment so 10k-point clouds are not dropped.
export FASTRTPS_DEFAULT_PROFILES_FILE := $(CURDIR)/config/fastdds_profile.xml
export PYTHONDONTWRITEBYTECODE := 1

.PHONY: setup setup-vulkan lint test demo bench clean

setup:
	@bash tools/setup.sh

# Software Vulkan (Mesa lavapipe from Debian bookworm-backports) in .vulkan/ for SAPIEN's
# camera where no GPU driver exists; ~10 s the first time, then a stamp check (a no-op
# where SAPIEN already finds a Vulkan device).  tools/hermetic.sh puts it in the tests'
# environment (.vulkan/env.sh).
setup-vulkan: setup
	@bash tools/setup_vulkan.sh

# Static checks (ruff; rules in pyproject.toml).
lint: setup
	@$(VENV)/bin/ruff check .

# The whole pytest suite, inside a private network namespace where `unshare -n` works
# (tools/hermetic.sh), else with the loopback-only environment above.
test: setup setup-vulkan
	@bash tools/hermetic.sh $(PY) -m pytest tests $(PYTEST_ARGS)

demo: setup
	@bash tools/hermetic.sh $(VENV)/bin/o2o demo

bench: setup
	@bash tools/hermetic.sh $(VENV)/bin/o2o bench

clean:
	rm -rf msg_schemas/build .setup-stamps demo_out .vulkan
