# Two commands set everything up on a fresh machine: `make run` and `make test`.
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

VENDOR := web_assets/vendor/.built
IK_COMPILED := $(VENV)/.ik_compiled

.PHONY: setup gl browser run headless test quick lint bench clean

setup: $(STAMP) $(VENDOR) $(IK_COMPILED) gl

# Reinstall only when the project's dependency list changes.
$(STAMP): pyproject.toml
	@command -v $(PYTHON) >/dev/null 2>&1 || { echo "error: $(PYTHON) not found; install Python 3.11" >&2; exit 1; }
	test -d $(VENV) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $(STAMP)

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

test: setup browser lint
	$(PY) -m pytest -q

# The quick inner loop: unit and property tests, no browser and no processes.
quick: setup
	$(PY) -m pytest -q -m "not browser and not process"

lint: setup
	$(PY) -m ruff check console tests robot_description
	$(PY) -m mypy

bench: setup
	$(PY) -m console bench ik --robot hdt_adroit --n 2000 --json
	$(PY) -m console bench pipeline --json

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache *.egg-info web_assets/vendor web_assets/node_modules build
