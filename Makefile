# asmpc developer entry points. Everything runs inside .venv/, created by `make install`.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
TABLES := build/unicycle.h5
AUV_TABLES := build/lauv.h5 build/remus100.h5

.PHONY: install demo demo-auv test test-all bench accuracy clean tamper fuzz

install: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[dev,bench]'
	touch $(STAMP)

$(TABLES): examples/unicycle.toml $(wildcard asmpc/offline/*.py asmpc/artifacts_schema/*.py asmpc/numerics/*.py) $(STAMP)
	mkdir -p build
	$(BIN)/asmpc-build examples/unicycle.toml -o $(TABLES)

build/%.h5: examples/%.toml $(wildcard asmpc/offline/*.py asmpc/artifacts_schema/*.py asmpc/models/*.py) $(STAMP)
	mkdir -p build
	$(BIN)/asmpc-build $< -o $@ --quiet

demo: $(TABLES)
	$(BIN)/asmpc-run examples/unicycle.toml --scenario examples/thesis_5_6_2.toml \
		--tables $(TABLES) --table --plot build/thesis_5_6_2.png --log build/thesis_5_6_2.csv
	@echo "plot: build/thesis_5_6_2.png   log: build/thesis_5_6_2.csv"

# the LAUV and REMUS 100 transits in a Gauss-Markov current (issue 9): JSON and plots in build/
demo-auv: $(AUV_TABLES)
	$(BIN)/asmpc-run examples/lauv.toml --scenario examples/lauv_transit_current.toml --tables build/lauv.h5 \
		--plot build/lauv_transit_current.png --json > build/lauv_transit_current.json
	$(BIN)/asmpc-run examples/remus100.toml --scenario examples/remus100_transit_current.toml \
		--tables build/remus100.h5 --plot build/remus100_transit_current.png --json > build/remus100_transit_current.json
	@echo "build/lauv_transit_current.{json,png}  build/remus100_transit_current.{json,png}"

# issue 12: synthetic LAUV logs under asmpc-identify plan's square waves -> asmpc-identify -> a config with
# model.parameters_file -> asmpc-build -> the transit flown on the true plant beside build/lauv.h5's;
# exit 1 if a target is missed (docs/identification.md, "Round trip"). Not part of `make test`.
# issue 12: the LAUV with its depth channel flies examples/lauv_depth_change.toml (JSON and plot in build/)
.PHONY: demo-depth
demo-depth: build/lauv_depth.h5
	$(BIN)/asmpc-run examples/lauv_depth.toml --scenario examples/lauv_depth_change.toml --tables build/lauv_depth.h5 \
		--plot build/lauv_depth_change.png --json > build/lauv_depth_change.json
	@echo "build/lauv_depth_change.{json,png}"

.PHONY: identify-demo
identify-demo: build/lauv.h5 $(STAMP)
	$(BIN)/python examples/identify_demo.py

test: $(STAMP)
	$(BIN)/python -m pytest -q

test-all: $(STAMP)
	$(BIN)/python -m pytest -q -m ''

bench: $(TABLES) $(AUV_TABLES) build/lauv_depth.h5
	$(BIN)/python benchmarks/bench_online.py --tables $(TABLES) --auv $(AUV_TABLES)
	$(BIN)/python benchmarks/bench_depth.py --tables build/lauv_depth.h5
	$(BIN)/python benchmarks/bench_onboard.py --tables build/lauv_depth.h5 --default-tables $(TABLES) --minutes 10 --realtime 10
	$(BIN)/python benchmarks/bench_hybrid.py --tables $(TABLES)
	$(BIN)/python benchmarks/bench_formation.py --tables $(TABLES)
	$(BIN)/python benchmarks/bench_identify.py
	$(BIN)/python benchmarks/slice_accuracy.py build/lauv.h5
	$(BIN)/python benchmarks/slice_accuracy.py build/remus100.h5
	$(BIN)/python benchmarks/bench_offline.py --tables $(TABLES)
	$(BIN)/python benchmarks/bench_campaign.py --tables $(TABLES)

# 1,000 random bit flips per mode (plain, re-sealed, re-sealed in HDF5 metadata), each load in
# its own process under a timeout; outcome classes and peak memory before refusal.
tamper: $(TABLES)
	$(BIN)/python benchmarks/bench_tamper.py --tables $(TABLES) --flips 1000

# >= 1e5 Controller.step calls over every input class (benchmarks/fuzz_runtime.py, seeded): exceptions,
# OK decisions into an obstacle, statuses per class; exit 1 if any check fails. FUZZ_ARGS=--json etc.
fuzz: $(TABLES) $(AUV_TABLES)
	$(BIN)/python benchmarks/fuzz_runtime.py --tables $(TABLES) --calls 120000 $(FUZZ_ARGS)
	$(BIN)/python benchmarks/fuzz_runtime.py --tables $(TABLES) --calls 20000 --mode ras $(FUZZ_ARGS)
	$(BIN)/python benchmarks/fuzz_auv.py $(AUV_TABLES) --calls 21000

clean:
	rm -rf build .pytest_cache

accuracy: $(STAMP)
	$(BIN)/python benchmarks/accuracy_report.py docs/accuracy.md
