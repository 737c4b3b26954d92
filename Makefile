# All set-up on a fresh machine: a venv with pinned packages (torch first, so
# nothing pulls a CUDA build), then coopt itself in editable mode, which
# compiles rem2d's episode loop next to its sources (setup.py, envs/rem2d/native.py).
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: run test image-test lint bench clean

run: $(STAMP)
	$(VENV)/bin/coopt run examples/quick-rem2d.yaml

# Two test files at a time (pytest-xdist, one per CPU): most of a test's time is spent waiting
# for a server, a Ray or a held run, and no test depends on the machine's speed.
test: $(STAMP)
	$(PY) -m pytest -n auto --dist loadfile

# docker/Dockerfile built with podman, a run inside it and compose's roles as containers (tests/test_image.py):
# about 25 minutes from nothing, so not part of `make test`; with podman's layer cache a rerun takes about 3 minutes.
# It installs podman and what the build needs first (scripts/install-podman.sh), which `make test` does not need.
image-test: $(STAMP)
	bash scripts/install-podman.sh
	$(PY) -m pytest -m image -p no:xdist tests/test_image.py

# ruff's lint and format check (rules and their exceptions in pyproject.toml); CI runs it before the tests.
lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

bench: $(STAMP)
	$(PY) benchmarks/throughput.py

$(STAMP): pyproject.toml setup.py requirements.lock scripts/build_evogym.py scripts/apt-install.sh \
          scripts/install-chromium.sh scripts/install-render-libs.sh \
          envs/rem2d/native.py envs/rem2d/drive.c envs/rem2d/drive.h
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip==25.3
	$(PY) -m pip install --quiet torch==2.13.0
	$(PY) -m pip install --quiet -r requirements.lock
	$(PY) scripts/build_evogym.py
	$(PY) -m pip install --quiet --no-deps -e .
	bash scripts/install-chromium.sh
	bash scripts/install-render-libs.sh
	touch $@

clean:
	rm -rf $(VENV) runs
