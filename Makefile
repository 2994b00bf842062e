# Two commands do everything: `make run` and `make test`. Each creates .venv and installs the
# package when missing (a stamp file keeps the second call fast).
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.hatp-installed

.PHONY: run test lint model clean browser

$(STAMP): pyproject.toml
	@command -v $(PYTHON) >/dev/null 2>&1 || { echo "python3.11 not found; set PYTHON=..."; exit 2; }
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[dev,recognition,distributed,web]'
	@touch $(STAMP)

run: $(STAMP)
	$(BIN)/hatp validate examples/draping
	$(BIN)/hatp plan examples/draping --gantt out/plan-gantt.png --json out/plan.json
	$(BIN)/hatp validate examples/draping --plan out/plan.json
	$(BIN)/hatp run examples/draping --commands examples/draping/scenario.yaml --gantt out/run-gantt.png

# The dashboard's browser test drives Debian's chromium; without it that one test skips.
browser:
	@command -v chromium >/dev/null 2>&1 || { command -v apt-get >/dev/null 2>&1 && [ "$$(id -u)" = 0 ] && \
		(apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null) \
		|| echo "chromium not installed: the browser test will skip"; }

test: $(STAMP) browser
	$(BIN)/python -m pytest -q

# The shipped synthetic draping-gesture model and the recorded example stream, from scratch.
model: $(STAMP)
	$(BIN)/hatp train --data synthetic --split subject --out src/hatp/recognition/models/draping_synthetic.pt
	$(BIN)/hatp synth-stream examples/draping/skeletons/synthetic_stream.npz

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/mypy src/hatp

clean:
	rm -rf $(VENV) build *.egg-info
