# Two commands on a fresh machine: `make demo` and `make test`.
# Both create .venv on first use and (re)install when pyproject.toml changes.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed-$(shell sha1sum pyproject.toml | cut -c1-12)
OUT     ?= results/demo
JOBS    ?= 2

.PHONY: demo test test-slow bench clean-venv

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[test]'
	@rm -f $(VENV)/.installed-*
	@touch $(STAMP)

demo: $(STAMP)
	$(BIN)/optnav run default --out $(OUT)
	@echo "demo results are in $(OUT)/ (metrics.json, log.parquet, trajectory.png/.pdf, waypoints.csv)"

test: $(STAMP)
	$(BIN)/python -m pytest -n $(JOBS)

test-slow: $(STAMP)
	$(BIN)/python -m pytest -m slow

bench: $(STAMP)
	$(BIN)/optnav bench sim --json

clean-venv:
	rm -rf $(VENV)
