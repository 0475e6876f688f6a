# DifNav on ROS 2 Jazzy. `make demo` and `make test` set everything up themselves (idempotent).
SHELL := /bin/bash
.DEFAULT_GOAL := help

.PHONY: help setup build test test-packages test-system demo paper-table clean

help:
	@echo "make setup   venv, pinned ROS 2 Jazzy wheels and dependencies, colcon build (idempotent)"
	@echo "make test    setup, then every test (colcon test per package + tests/ across processes)"
	@echo "make demo    setup, then simulator + navigator with the bundled checkpoint on a few episodes"
	@echo "make paper-table OUT=DIR   the paper dataset from its seed, the three bundled per-scene checkpoints on it"
	@echo "make clean   remove build outputs (keeps the venv and generated data)"

setup:
	@scripts/setup.sh

build: setup

test: setup
	@scripts/run_tests.sh

demo: setup
	@source ./env.sh && scripts/demo.sh

OUT ?= out/paper_table
paper-table: setup
	@source ./env.sh && python -m difnav_policy.cli.paper table --out "$(OUT)"

clean:
	rm -rf ros2_ws/build ros2_ws/install ros2_ws/log
