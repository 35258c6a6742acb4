# Two commands from a fresh clone: `make demo` and `make test`. Both create .venv when it is
# missing and install what they need (the CPU build of torch first when torch is absent).
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp
TORCH ?= torch==2.13.0

RLLIB_VENV ?= .venv-rllib
RLLIB_STAMP := $(RLLIB_VENV)/.installed-stamp

.PHONY: install demo test bench table1 clean rllib-install test-rllib

$(STAMP): setup.cfg pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	@$(PY) -c "import torch" 2>/dev/null || $(PY) -m pip install "$(TORCH)"
	$(PY) -m pip install -e ".[all]"
	@touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/uav-formation demo --out outputs

test: $(STAMP)
	$(PY) -m pytest

bench: $(STAMP)
	$(PY) benchmarks/bench_sim.py

# Ray RLlib in a venv of its own: ray 2.60 pins gymnasium 1.2.2, the main suite runs on the newest
$(RLLIB_STAMP): setup.cfg pyproject.toml
	@test -x $(RLLIB_VENV)/bin/python || $(PYTHON) -m venv $(RLLIB_VENV)
	@$(RLLIB_VENV)/bin/python -c "import torch" 2>/dev/null || $(RLLIB_VENV)/bin/python -m pip install "$(TORCH)"
	$(RLLIB_VENV)/bin/python -m pip install -e ".[train,test,rllib]"
	@touch $(RLLIB_STAMP)

rllib-install: $(RLLIB_STAMP)

test-rllib: $(RLLIB_STAMP)
	$(RLLIB_VENV)/bin/python -m pytest -q tests/test_rllib.py

# the README's Table I (about 15 min on 2 cores): every method, three densities, test seeds 0-9, full physics
table1: $(STAMP)
	$(VENV)/bin/uav-formation compare --scenarios paper-low,paper-medium,paper-high \
		--controllers mappo,mappo-bare,iapf,vrb,leader,fly-at-target+shield,fly-at-target,random --seeds 0-9 --out outputs/table1

clean:
	rm -rf outputs build dist *.egg-info .pytest_cache
