# vrdemo: two commands do all the set-up on a fresh machine.
#   make demo   create/update .venv, install vrdemo, run the pipeline on the shipped samples
#   make test   create/update .venv, run the test suite
# .venv is installed from requirements.lock (exact versions, hashed; `make lock` refreshes it),
# then vrdemo itself and its LeRobot env plugin (plugins/lerobot_env_vrdemo) with --no-deps.
SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
DEMO_OUT ?= outputs/demo
PYTEST_ARGS ?= -n 2
# Every figure in docs/ was measured on the versions pinned here; the lock covers these extras.
LOCK := requirements.lock
LOCK_EXTRAS := test ray captures
PIP_VERSION := 26.3.1
# uv resolves the lock (`make lock`); it lives in its own venv so .venv holds only what the lock says.
UV_VERSION := 0.13.15
LOCK_TOOLS := .lock-tools
LOCK_ARGS ?=

# A working Python 3.12 (python3.12 on PATH, else pyenv's): tools/find-python312.
PYTHON312 := $(shell tools/find-python312)

WEB := vrdemo/record/web
WEB_STAMP := $(WEB)/dist/.built

.PHONY: demo test test-fast test-corpus venv lock lint format clean system-deps web

venv: $(STAMP)

# LeRobot finds vrdemo's envs through this plugin (lerobot-eval --env.type=vrdemo_hand / vrdemo_lift).
PLUGIN := plugins/lerobot_env_vrdemo

$(STAMP): pyproject.toml $(LOCK) $(PLUGIN)/pyproject.toml
	@if [ -z "$(PYTHON312)" ]; then \
	  echo "vrdemo needs Python 3.12 (lerobot 0.6.1 requires >=3.12): none found as python3.12 on PATH or in pyenv." >&2; \
	  echo "Install it, e.g. 'pyenv install 3.12' or your distribution's python3.12 package, then rerun." >&2; exit 1; fi
	@[ -x $(PY) ] || { echo "creating $(VENV) with $(PYTHON312)"; $(PYTHON312) -m venv $(VENV); }
	$(PY) -m pip install --quiet pip==$(PIP_VERSION)
	$(PY) -m pip install --quiet --require-hashes -r $(LOCK)
	$(PY) -m pip install --quiet --no-deps -e .
	$(PY) -m pip install --quiet --no-deps -e $(PLUGIN)
	@$(PY) -m pip check >/dev/null || { $(PY) -m pip check; \
	  echo "$(LOCK) does not satisfy pyproject.toml: run 'make lock' and commit $(LOCK)" >&2; exit 1; }
	@touch $(STAMP)

# Re-resolve $(LOCK) from pyproject.toml for Linux x86_64, Python 3.12, keeping every pin that
# still fits (uv prefers the versions already in the output file): run it after editing the
# dependencies. `make lock LOCK_ARGS=--upgrade` moves everything to the newest allowed,
# `make lock LOCK_ARGS='--upgrade-package mujoco'` one package; figures measured before may move.
lock:
	@[ -x $(LOCK_TOOLS)/bin/uv ] || { $(PYTHON312) -m venv $(LOCK_TOOLS) && \
	  $(LOCK_TOOLS)/bin/pip install --quiet uv==$(UV_VERSION); }
	$(LOCK_TOOLS)/bin/uv pip compile pyproject.toml $(addprefix --extra ,$(LOCK_EXTRAS)) \
	  --python-version 3.12 --python-platform x86_64-unknown-linux-gnu --generate-hashes \
	  --custom-compile-command 'make lock' --quiet $(LOCK_ARGS) -o $(LOCK)

# Offscreen rendering needs an EGL implementation (Mesa works without a GPU); the
# dataset report's test opens it in a real headless browser (Debian's chromium);
# lerobot decodes camera videos with torchcodec, which loads FFmpeg's shared libraries
# (libavcodec/-format/-util/-device/-filter, libswscale, libswresample of FFmpeg 4-8:
# Debian 12's ffmpeg package brings 5.1). All are installed only when missing, and only
# where apt-get can (as root).
system-deps:
	@if ! ldconfig -p 2>/dev/null | grep -q 'libEGL.so.1'; then \
	  echo "installing Mesa EGL for offscreen rendering"; \
	  apt-get update -qq && apt-get install -y -qq libegl1 libgl1-mesa-dri libegl-mesa0 >/dev/null; fi
	@if ! ldconfig -p 2>/dev/null | grep -q 'libavdevice.so'; then \
	  if command -v apt-get >/dev/null 2>&1 && [ "$$(id -u)" = 0 ]; then \
	    echo "installing FFmpeg's libraries for decoding camera videos (torchcodec)"; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends ffmpeg >/dev/null; \
	  else echo "no FFmpeg libraries and no way to install them here: camera videos will not decode (install ffmpeg)" >&2; fi; fi
	@if ! command -v chromium >/dev/null 2>&1 && ! command -v chromium-browser >/dev/null 2>&1; then \
	  if command -v apt-get >/dev/null 2>&1 && [ "$$(id -u)" = 0 ]; then \
	    echo "installing chromium for the report's browser test"; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null \
	      || echo "chromium could not be installed; the browser test will be skipped with that reason" >&2; \
	  else echo "no chromium and no way to install it here; the browser test will be skipped" >&2; fi; fi

# The WebXR page of `vrdemo record`: three.js (+ Meta's iwer emulator for tests) bundled with
# esbuild from the lock file. Needs Node.js 20 and npm (the npm registry at set-up only).
web: $(WEB_STAMP)

$(WEB_STAMP): $(WEB)/package.json $(WEB)/package-lock.json $(wildcard $(WEB)/src/*.js)
	@command -v npm >/dev/null 2>&1 || { echo "vrdemo record's web app needs Node.js 20 and npm to build (https://nodejs.org); install them and rerun" >&2; exit 1; }
	cd $(WEB) && npm ci --no-audit --no-fund --loglevel=error && npm run --silent build
	@touch $@

demo: $(STAMP) system-deps web
	$(VENV)/bin/vrdemo demo --out $(DEMO_OUT)

test: $(STAMP) system-deps web
	@set +e; $(PY) -m pytest $(PYTEST_ARGS); rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "pytest collected no tests: that is a failure here" >&2; exit 1; fi; exit $$rc

# The edit loop: the suite without the tests marked slow (more than ~10 s each).
test-fast: $(STAMP) system-deps web
	@set +e; $(PY) -m pytest -m 'not slow and not corpus' $(PYTEST_ARGS); rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "pytest collected no tests: that is a failure here" >&2; exit 1; fi; exit $$rc

# ruff's lint and format check (rules in pyproject.toml), mypy (the packages in [tool.mypy] files), and the
# docs: links, pictures and the README's commands (tools/check_docs.py), the generated pages current; .ci/run runs it.
lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/mypy
	$(PY) tools/check_docs.py
	$(VENV)/bin/vrdemo report results --check
	$(VENV)/bin/vrdemo report cli --check

# Rewrites files: sorts imports and applies ruff's formatter ([tool.ruff.format]).
format: $(STAMP)
	$(VENV)/bin/ruff check --select I --fix .
	$(VENV)/bin/ruff format .

# The tests on the corpus of real human hands (not committed; tests/corpus.py says where
# they look for it, docs/ingest.md how to build it): never part of `make test`.
test-corpus: $(STAMP) system-deps
	@$(PY) tests/corpus.py
	@set +e; $(PY) -m pytest -m corpus $(PYTEST_ARGS); rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "pytest collected no corpus tests: that is a failure here" >&2; exit 1; fi; exit $$rc

clean:
	rm -rf $(VENV) $(LOCK_TOOLS) outputs .pytest_cache .mypy_cache .ruff_cache $(WEB)/node_modules $(WEB)/dist
