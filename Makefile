# asmpc developer entry points. Everything runs inside .venv/, created by `make install`.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
TABLES := build/unicycle.h5

.PHONY: install demo test test-all bench accuracy clean tamper fuzz

install: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[dev,bench]'
	touch $(STAMP)

$(TABLES): examples/unicycle.toml $(wildcard asmpc/offline/*.py asmpc/artifacts_schema/*.py asmpc/numerics/*.py) $(STAMP)
	mkdir -p build
	$(BIN)/asmpc-build examples/unicycle.toml -o $(TABLES)

demo: $(TABLES)
	$(BIN)/asmpc-run examples/unicycle.toml --scenario examples/thesis_5_6_2.toml \
		--tables $(TABLES) --table --plot build/thesis_5_6_2.png --log build/thesis_5_6_2.csv
	@echo "plot: build/thesis_5_6_2.png   log: build/thesis_5_6_2.csv"

test: $(STAMP)
	$(BIN)/python -m pytest -q

test-all: $(STAMP)
	$(BIN)/python -m pytest -q -m ''

bench: $(TABLES)
	$(BIN)/python benchmarks/bench_online.py --tables $(TABLES)
	$(BIN)/python benchmarks/bench_offline.py --tables $(TABLES)
	$(BIN)/python benchmarks/bench_campaign.py --tables $(TABLES)

# 1,000 random bit flips per mode (plain, re-sealed, re-sealed in HDF5 metadata), each load in
# its own process under a timeout; outcome classes and peak memory before refusal.
tamper: $(TABLES)
	$(BIN)/python benchmarks/bench_tamper.py --tables $(TABLES) --flips 1000

# >= 1e5 Controller.step calls over every input class (benchmarks/fuzz_runtime.py, seeded): exceptions,
# OK decisions into an obstacle, statuses per class; exit 1 if any check fails. FUZZ_ARGS=--json etc.
fuzz: $(TABLES)
	$(BIN)/python benchmarks/fuzz_runtime.py --tables $(TABLES) --calls 120000 $(FUZZ_ARGS)

clean:
	rm -rf build .pytest_cache

accuracy: $(STAMP)
	$(BIN)/python benchmarks/accuracy_report.py docs/accuracy.md
