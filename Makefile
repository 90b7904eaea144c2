# The commands that do everything on a fresh machine: `make demo` and `make test`.
# They install uv (when missing), the virtual environment and the locked packages first.

PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install demo test test-fast bench lint clean

install: $(STAMP)

# uv runs as `python3 -m uv`: right after `pip install uv` no shell shim (pyenv) may exist yet.
$(STAMP): pyproject.toml uv.lock
	@$(PYTHON) -m uv --version >/dev/null 2>&1 || $(PYTHON) -m pip install --quiet uv
	$(PYTHON) -m uv sync --frozen --all-extras
	@touch $@

demo: install
	$(BIN)/graspcycle pipeline configs/quickstart.yaml

test: install
	$(BIN)/pytest -q

test-fast: install
	$(BIN)/pytest -q -m "not slow"

bench: install
	$(BIN)/python -m benchmarks

lint: install
	$(BIN)/ruff check .

clean:
	rm -rf runs .pytest_cache
