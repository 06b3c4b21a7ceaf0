# Every test of the project: Rust (workspace), the no_std build of ecc-core, and Python.
# `make test` is the command README gives and .ci/run calls.
CARGO ?= cargo
THUMB := thumbv7em-none-eabihf

PYTHON ?= python3

.PHONY: test test-rust test-nostd test-examples test-python bench fmt

test: test-rust test-nostd test-examples test-python

# Unit, integration and bench-smoke tests, then doctests (not part of --all-targets).
# The MCAP tests read every log back with the official Python `mcap` reader (pip install mcap).
test-rust:
	$(CARGO) test --workspace --all-targets --locked --no-fail-fast -- --quiet
	$(CARGO) test --workspace --doc --locked -- --quiet

# Where cargo puts the binaries the figure scripts and the Python tests run.
TARGET_DIR := $(abspath $(or $(CARGO_TARGET_DIR),target))

# The paper's figures as PNGs, headless (matplotlib's Agg backend), checked to exist and be non-trivial:
# the simulator's (plot_figures.py), then Fig. 8 from the log of a 10 s walk of ecc-controller on its
# defaults (the virtual robot over SLCAN on a pseudo-terminal).
FIGURES := fig3 fig5 fig6 fig7 fig9 fig12 fig13 fig8 fig8_zmp
# Both release binaries in one cargo invocation: one feature resolution, so ecc-core and ecc-sim are
# compiled once for both (a bare `--bin ecc-controller` would select every default member and build
# ecc-core a second time with its default features).
RELEASE_BINS := $(CARGO) build --release -p ecc-sim -p ecc --bin ecc-sim --bin ecc-controller --locked
test-examples:
	$(RELEASE_BINS)
	rm -rf target/figures
	$(PYTHON) examples/plot_figures.py --bin $(TARGET_DIR)/release/ecc-sim --out $(CURDIR)/target/figures --sweep-steps 6
	$(TARGET_DIR)/release/ecc-controller --duration 10 --log $(CURDIR)/target/figures/ecc-controller.mcap
	$(PYTHON) examples/plot_fig8.py $(CURDIR)/target/figures/ecc-controller.mcap --out $(CURDIR)/target/figures
	$(PYTHON) -c "import pathlib,sys; fs=sorted(pathlib.Path('target/figures').glob('*.png')); \
	  print('figures:', *[f'{f.name} ({f.stat().st_size} B)' for f in fs]); \
	  sys.exit(0 if {f.stem for f in fs} == set('$(FIGURES)'.split()) and all(f.stat().st_size > 20000 for f in fs) else 1)"

# The Python bindings (crates/ecc-py): the wheel built by maturin (PEP 517, `pip install
# ./crates/ecc-py`) into a fresh venv under target/, its stubs checked against the module by
# mypy's stubtest and against their users (examples, bench, tests) by mypy, then pytest against
# the installed wheel. The bit-identity tests compare with the ecc-sim binary built here.
PYENV := target/pyenv
test-python:
	$(RELEASE_BINS)
	rm -rf $(PYENV)
	$(PYTHON) -m venv $(PYENV)
	$(PYENV)/bin/python -m pip install --quiet --disable-pip-version-check ./crates/ecc-py pytest numpy mypy mcap matplotlib "dask[distributed]" pandas websockets jsonschema types-jsonschema
	cd $(PYENV) && bin/python -m mypy.stubtest ecc
	cd crates/ecc-py && $(CURDIR)/$(PYENV)/bin/python -m mypy --cache-dir $(CURDIR)/target/mypy-cache examples bench tests
	cd crates/ecc-py && ECC_SIM_BIN="$(TARGET_DIR)/release/ecc-sim" ECC_CONTROLLER_BIN="$(TARGET_DIR)/release/ecc-controller" \
	  $(CURDIR)/$(PYENV)/bin/python -m pytest -p no:cacheprovider -rs tests

# ecc-core must build without std; for the Cortex-M target when it is installed, else on the host.
test-nostd:
	@if rustup target list --installed 2>/dev/null | grep -q $(THUMB); then \
		echo "no_std build of ecc-core for $(THUMB)"; \
		$(CARGO) build -p ecc-core --no-default-features --features libm --target $(THUMB) --locked; \
	else \
		echo "$(THUMB) not installed: host no_std build of ecc-core"; \
		$(CARGO) build -p ecc-core --no-default-features --features libm --locked; \
	fi

bench:
	$(CARGO) bench --bench core

fmt:
	$(CARGO) fmt --all
