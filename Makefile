# Two entry points for a fresh machine: `make demo` and `make test`.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test test-fast lint bench clean

$(STAMP): pyproject.toml
	@command -v $(PYTHON) >/dev/null 2>&1 || { echo "error: $(PYTHON) not found; set PYTHON=..." >&2; exit 1; }
	test -d $(VENV) || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[test]'
	touch $(STAMP)

DEMO := build/demo
UGV := $(BIN)/ugvhdl

# The thesis flow on the RC-truck design: check, float reference, bit-true model, the RTL cycle by cycle,
# the comparison of figures 31-40, then Verilog, resources and timing for the XUP board and the autopilot.
demo: $(STAMP)
	$(UGV) check designs/rc_truck.yaml
	$(UGV) simulate designs/rc_truck.yaml -m star -b float -o $(DEMO)/star-float
	$(UGV) simulate designs/rc_truck.yaml -m star -b fixed -o $(DEMO)/star-fixed
	$(UGV) simulate designs/rc_truck.yaml -m star -b amaranth -o $(DEMO)/star-amaranth --vcd $(DEMO)/star.vcd
	$(UGV) simulate designs/rc_truck.yaml -m double_loop -b float -o $(DEMO)/double_loop-float
	$(UGV) simulate designs/rc_truck.yaml -m double_loop -b fixed -o $(DEMO)/double_loop-fixed
	$(UGV) compare $(DEMO)/star-float $(DEMO)/star-amaranth -o $(DEMO)/star-compare
	$(UGV) compare $(DEMO)/star-fixed $(DEMO)/star-amaranth -o $(DEMO)/star-fixed-vs-amaranth
	$(UGV) compare $(DEMO)/double_loop-float $(DEMO)/double_loop-fixed -o $(DEMO)/double_loop-compare
	$(UGV) build designs/rc_truck.yaml -o $(DEMO)/build
	@echo "demo outputs are in $(DEMO)/"

lint: $(STAMP)
	$(BIN)/ruff check ugvhdl boards tests benchmarks
	$(BIN)/ruff format --check ugvhdl boards tests benchmarks

test: lint
	$(BIN)/python -m pytest -n 2 --dist worksteal -q

test-fast: $(STAMP)
	$(BIN)/python -m pytest -n 2 -q -m "not slow"

bench: $(STAMP)
	$(BIN)/python benchmarks/run.py

clean:
	rm -rf build
