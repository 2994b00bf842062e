# Two commands do everything: `make run` and `make test`. Each creates .venv and installs the
# package when missing (a stamp file keeps the second call fast).
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.hatp-installed

.PHONY: run test lint model clean browser pose-env ros2-demo

$(STAMP): pyproject.toml
	@command -v $(PYTHON) >/dev/null 2>&1 || { echo "python3.11 not found; set PYTHON=..."; exit 2; }
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[dev,recognition,distributed,web,ros2]'
	@touch $(STAMP)

run: $(STAMP)
	$(BIN)/hatp validate examples/draping
	$(BIN)/hatp plan examples/draping --gantt out/plan-gantt.png --json out/plan.json
	$(BIN)/hatp validate examples/draping --plan out/plan.json
	$(BIN)/hatp run examples/draping --plan out/plan.json --commands examples/draping/scenario.yaml \
		--gantt out/run-gantt.png

# The dashboard's browser test drives Debian's chromium; without it that one test skips.
browser:
	@command -v chromium >/dev/null 2>&1 || { command -v apt-get >/dev/null 2>&1 && [ "$$(id -u)" = 0 ] && \
		(apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null) \
		|| echo "chromium not installed: the browser test will skip"; }

# Inside a network namespace with only loopback: DDS discovery (the ROS 2 tests) and every other
# test can reach nothing but this machine. Two pytest-xdist workers, a test file each at a time:
# about half the suite's wall time is spent waiting on other processes (nodes, a browser, ROS 2
# goals), which the other worker fills; each worker has a DDS domain of its own (conftest.py).
test: $(STAMP) browser
	ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST scripts/loopback-only $(BIN)/python -m pytest -q \
		-n 2 --dist loadfile

# The shipped synthetic draping-gesture model and the recorded example stream, from scratch.
model: $(STAMP)
	$(BIN)/hatp train --data synthetic --split subject --out src/hatp/recognition/models/draping_synthetic.pt
	$(BIN)/hatp synth-stream examples/draping/skeletons/synthetic_stream.npz

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/mypy src/hatp

# The pose node's own environment: MediaPipe 0.10.21 needs numpy<2 and protobuf<5, which OR-Tools
# >= 9.10 in .venv (protobuf 5 or later) cannot share. `import hatp` loads OR-Tools only when a
# solver that needs it is asked for, so hatp's core dependencies come without it; hatp itself goes
# in editable without its pins. The pose model ships in the MediaPipe wheel: nothing is downloaded
# at run time.
POSE_VENV := .venv-pose
POSE_STAMP := $(POSE_VENV)/.hatp-pose-installed

$(POSE_STAMP): pyproject.toml
	@command -v $(PYTHON) >/dev/null 2>&1 || { echo "python3.11 not found; set PYTHON=..."; exit 2; }
	@test -x $(POSE_VENV)/bin/python || $(PYTHON) -m venv $(POSE_VENV)
	$(POSE_VENV)/bin/python -m pip install -q --upgrade pip
	$(POSE_VENV)/bin/python -m pip install -q mediapipe==0.10.21 'numpy<2' 'protobuf<5' \
		eclipse-zenoh $$($(POSE_VENV)/bin/python -c 'import tomllib; \
		deps = tomllib.load(open("pyproject.toml", "rb"))["project"]["dependencies"]; \
		print(" ".join(d for d in deps if not d.startswith("ortools")))')
	$(POSE_VENV)/bin/python -m pip install -q --no-deps -e .
	@touch $(POSE_STAMP)

pose-env: $(POSE_STAMP)

clean:
	rm -rf $(VENV) build *.egg-info

# The scripted draping scenario over ROS 2: the fake robot in its own process serves the robot's
# primitives (actions and a service), hatp runs the cell against it 50 times faster than real time
# (the robot's durations scaled to match), inside the loopback-only namespace; ends with the
# summary. The fake robot's log: out/ros2-fake-robot.log.
ROS2_SPEED := 50
ros2-demo: $(STAMP)
	@mkdir -p out
	ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST scripts/loopback-only bash -c ' \
		$(BIN)/hatp node fake-robot examples/draping --commands examples/draping/scenario.yaml \
			--durations-scale $$($(BIN)/python -c "print(1 / $(ROS2_SPEED))") \
			> out/ros2-fake-robot.log 2>&1 & \
		robot=$$!; trap "kill $$robot; wait $$robot" EXIT; \
		$(BIN)/hatp run examples/draping --ros2 examples/draping/ros2.yaml \
			--commands examples/draping/scenario.yaml --speed $(ROS2_SPEED) --no-live --log \
			--gantt out/ros2-gantt.png'
