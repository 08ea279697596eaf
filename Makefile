# Developer entry points. `make test` is the test command of the README and CI.
PY ?= python

.PHONY: test lint test-rs test-py build-dev bench bench-py fmt

test: lint test-rs test-py

lint:
	cargo fmt --all -- --check
	cargo clippy --workspace --all-targets --locked -- -D warnings
	$(PY) -m ruff check python tests benches
	$(PY) -m ruff format --check python tests benches
	$(PY) -m mypy.stubtest gdil._core  # the hand-written stubs match the built extension

test-rs:
	cargo test --locked

test-py:
	$(PY) -m pytest -q

# Editable install of the extension (release profile) into the active environment.
build-dev:
	rm -f python/gdil/*.so
	$(PY) -m pip install --no-build-isolation -e '.[test]'

fmt:
	cargo fmt --all
	$(PY) -m ruff format python tests benches
	$(PY) -m ruff check --fix python tests benches

bench:
	cargo bench

bench-py:
	$(PY) benches/compare.py
