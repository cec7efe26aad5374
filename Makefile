# Set-up and everyday commands. Every target installs what it needs first.
PYTHON ?= python3
VENV   ?= .venv
BIN     = $(VENV)/bin
PORT   ?= 5006
HOST   ?= localhost

.PHONY: setup chromium nginx serve class test lint bench reproduce

$(BIN)/muscle-core: pyproject.toml requirements.lock
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -c requirements.lock -e ".[app,sweep,test,dev]"
	touch $@

setup: $(BIN)/muscle-core

# Debian's Chromium for the browser tests (Playwright cannot download its own here).
chromium:
	@test -x /usr/bin/chromium || { \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq chromium >/dev/null; }

# Debian's nginx for the sticky-routing tests (tests/deploy/test_sticky_routing.py).
nginx:
	@command -v nginx >/dev/null || test -x /usr/sbin/nginx || { \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq nginx >/dev/null; }

serve: setup
	$(BIN)/panel serve app --port $(PORT) --address 0.0.0.0 --allow-websocket-origin localhost:$(PORT) --liveness --show

# A class from this machine, served as the lab image serves it (deploy/entrypoint.py: one
# process per core, at most two, behind nginx; the lab's limits). HOST: the name the
# students' browsers use for this machine.
class: setup nginx
	@if [ "$(HOST)" = localhost ]; then echo "make class: HOST=localhost: only a browser on this machine (http://localhost:$(PORT)/app) can connect; for a class, HOST=<this machine's name as the students type it>" >&2; fi
	exec env PANEL_PORT='$(PORT)' PANEL_ALLOW_WEBSOCKET_ORIGIN='$(HOST):$(PORT)' $(BIN)/python deploy/entrypoint.py

# pytest exits 5 when it collects nothing; that is not a pass.
test: setup chromium nginx
	$(BIN)/python -m pytest; rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "pytest collected no tests" >&2; exit 1; fi; exit $$rc

lint: setup
	$(BIN)/ruff check src app tests benchmarks deploy
	$(BIN)/ruff format --check src app tests benchmarks deploy
	$(BIN)/mypy

bench: setup
	$(BIN)/python benchmarks/run_all.py

reproduce: setup
	$(BIN)/muscle-core reproduce --out out/figures
