# Two commands do everything: `make run` and `make test`. Each creates .venv and installs the
# package when missing (a stamp file keeps the second call fast).
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.hatp-installed

.PHONY: run test lint model clean

$(STAMP): pyproject.toml
	@command -v $(PYTHON) >/dev/null 2>&1 || { echo "python3.11 not found; set PYTHON=..."; exit 2; }
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[dev,recognition]'
	@touch $(STAMP)

run: $(STAMP)
	$(BIN)/hatp validate examples/draping
	$(BIN)/hatp plan examples/draping --gantt out/plan-gantt.png --json out/plan.json
	$(BIN)/hatp validate examples/draping --plan out/plan.json
	$(BIN)/hatp run examples/draping --commands examples/draping/scenario.yaml --gantt out/run-gantt.png

test: $(STAMP)
	$(BIN)/python -m pytest -q

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/mypy src/hatp

clean:
	rm -rf $(VENV) build *.egg-info
