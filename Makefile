# Two commands set everything up on a fresh machine: `make run` and `make test`.
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

VENDOR := web_assets/vendor/.built
IK_COMPILED := $(VENV)/.ik_compiled

.PHONY: setup gl browser run headless test quick lint docs lock bench clean

setup: $(STAMP) $(VENDOR) $(IK_COMPILED) gl

# Every package at the version in requirements.lock (what CI got), then the project itself;
# again only when the lock or the project's dependency list changes. `make lock` renews it.
# pip installs uv at the lock's version, and uv the rest, compiled to bytecode as pip does
# (where PYTHONDONTWRITEBYTECODE is set, as here, nothing else would): 20 s against pip's
# 70 s from a fresh clone here (docs/decisions/0005).
UV := $(VENV)/bin/uv
$(STAMP): pyproject.toml requirements.lock
	@command -v $(PYTHON) >/dev/null 2>&1 || { echo "error: $(PYTHON) not found; install Python 3.11" >&2; exit 1; }
	test -d $(VENV) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet "$$(grep -m1 '^uv==' requirements.lock)"
	$(UV) pip install --python $(PY) --quiet --compile-bytecode -r requirements.lock
	$(UV) pip install --python $(PY) --quiet --no-deps -e .
	touch $(STAMP)

# The lock, resolved again from pyproject.toml (newest versions allowed; then make test).
lock: $(STAMP)
	$(UV) pip compile pyproject.toml --extra test --extra docs --python-version 3.11 \
		--python-platform x86_64-manylinux_2_28 --upgrade --quiet -o requirements.lock

# The IK's compiled descent (numba), built into its cache beside the source now, so that
# the first console does not spend seconds compiling it.
$(IK_COMPILED): $(STAMP) console/pipeline/ik_kernel.py
	$(PY) -c "from console.robots import load_robot; load_robot()"
	touch $(IK_COMPILED)

# The web pages' third-party files (MediaPipe's wasm from npm, the hand model from the
# mediapipe wheel), fetched at set-up so that nothing downloads at run time. Needs npm
# (Debian's nodejs and npm are installed when missing).
$(VENDOR): $(STAMP) web_assets/build_vendor.py web_assets/package.json web_assets/package-lock.json
	@command -v npm >/dev/null 2>&1 || { apt-get update -qq && \
		DEBIAN_FRONTEND=noninteractive apt-get install -y -qq nodejs npm >/dev/null; }
	$(PY) web_assets/build_vendor.py
	touch $(VENDOR)

# MuJoCo renders the vehicle's camera offscreen on the CPU through Mesa's EGL (llvmpipe):
# Debian's libegl1, libegl-mesa0 and libgl1-mesa-dri, installed here when missing.
gl:
	@ldconfig -p 2>/dev/null | grep -q libEGL_mesa.so.0 || { apt-get update -qq && \
		DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libegl1 libegl-mesa0 \
		libgl1-mesa-dri >/dev/null; }

# Debian's Chromium drives the browser tests (Playwright with executable_path; no browser
# downloads); openssl makes the certificates of the Zenoh TLS test. Installed here when
# missing; needs root, as on the project's machines.
browser:
	@command -v chromium >/dev/null 2>&1 && command -v openssl >/dev/null 2>&1 || { \
		apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
		chromium openssl >/dev/null; }
	@command -v chromium >/dev/null 2>&1 || { echo "error: chromium not installed" >&2; exit 1; }
	@command -v openssl >/dev/null 2>&1 || { echo "error: openssl not installed" >&2; exit 1; }

run: setup
	$(PY) -m console --sim mujoco

headless: setup
	$(PY) -m console --headless --input demo --auto-start --duration 20

# Every test on two workers (pytest-xdist): the process and browser tests first, the
# unit, slow and socket tests filling in beside them; the two-minute link soak
# (wall-clock time, little CPU) beside it all (docs/decisions/0006).
# CONSOLE_UNIT_GUARD: an unmarked test that opens a socket fails, named (docs/testing.md).
UNIT := not browser and not process
test: setup browser lint docs
	@$(PY) -m pytest -q -p no:cacheprovider -m soak > .soak.log 2>&1 & soak=$$!; \
	CONSOLE_UNIT_GUARD=1 $(PY) -m pytest -q -n 2 -m "not soak"; tested=$$?; \
	wait $$soak; soaked=$$?; echo "--- the link soak:"; tail -n 30 .soak.log; \
	test $$tested -eq 0 -a $$soaked -eq 0

# The quick inner loop (about a minute): unit and property tests, no sockets or processes,
# the properties on a tenth of their draws.
quick: setup
	CONSOLE_UNIT_GUARD=1 HYPOTHESIS_PROFILE=quick $(PY) -m pytest -q -n 2 \
		-m "$(UNIT) and not socket and not slow"

lint: setup
	$(PY) -m ruff check console tests robot_description
	$(PY) -m mypy
	$(VENV)/bin/lint-imports --no-cache

# The documentation site (docs/, mkdocs.yml) into build/site; --strict: a broken link fails.
docs: setup
	NO_MKDOCS_2_WARNING=1 $(PY) -m mkdocs build --strict --quiet

bench: setup
	$(PY) -m console bench ik --robot hdt_adroit --n 2000 --json
	$(PY) -m console bench pipeline --json

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache *.egg-info web_assets/vendor web_assets/node_modules build
