# Developer entry points. `make test` is the test command of the README and CI.
PY ?= python

.PHONY: test lint test-rs test-py build-dev wheel test-wheel bench bench-py fmt

test: lint test-rs test-py

lint:
	cargo fmt --all -- --check
	cargo clippy --workspace --all-targets --locked -- -D warnings
	$(PY) -m ruff check python tests benches scripts
	$(PY) -m ruff format --check python tests benches scripts
	$(PY) -m mypy.stubtest gdil._core  # the hand-written stubs match the built extension

test-rs:
	cargo test --locked

test-py:
	$(PY) -m pytest -q

# Editable install of the extension (release profile) into the active environment.
build-dev:
	rm -f python/gdil/*.so
	$(PY) -m pip install --no-build-isolation -e '.[test]'

# The release files: the sdist, and the abi3 wheel (CPython >= 3.10, manylinux_2_28)
# built FROM that sdist, so a wheel in dist/ proves the sdist builds. zig (the
# ziglang package) links against glibc 2.28 whatever this machine's glibc is.
# Needs maturin and ziglang (pip install maturin ziglang); target/ is reused.
DIST ?= dist
WHEEL_FLAGS ?= --release --zig --compatibility manylinux_2_28 --locked
wheel:
	rm -rf $(DIST) && mkdir -p $(DIST)
	maturin sdist -o $(DIST)
	tmp=$$(mktemp -d) && trap 'rm -rf "$$tmp"' EXIT && \
	tar -xzf $(DIST)/gdil-*.tar.gz -C "$$tmp" && \
	cd "$$tmp"/gdil-* && CARGO_TARGET_DIR=$(CURDIR)/target \
	nice -n 10 maturin build $(WHEEL_FLAGS) -o $(CURDIR)/$(DIST)
	ls -l $(DIST)

# The wheel as users get it: fresh venvs of Python 3.10/3.12/3.13, no Rust on PATH.
test-wheel:
	scripts/test_wheel.sh

fmt:
	cargo fmt --all
	$(PY) -m ruff format python tests benches scripts
	$(PY) -m ruff check --fix python tests benches scripts

bench:
	cargo bench

bench-py:
	$(PY) benches/compare.py
