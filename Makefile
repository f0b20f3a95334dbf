# ROVTrack: the two commands a user needs.
#   make demo  -- set up .venv and run the paper reproduction (Examples 1 and 2) into results/
#   make test  -- set up .venv and run the linter and the whole test suite
# torch is pinned to the CPU build 2.13.0 in the install step (any other spelling pulls a
# multi-GB CUDA build); the package metadata keeps a sane range.

PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-rovtrack
TORCH  := torch==2.13.0
RESULTS ?= results/paper-$(shell date +%Y%m%d-%H%M%S)

.PHONY: test demo bench robustness learned lint venv clean

venv: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet $(TORCH)
	$(PY) -m pip install --quiet -e ".[test,rl,ray]" $(TORCH)
	touch $(STAMP)

lint: $(STAMP)
	$(PY) -m ruff check .

test: lint
	$(PY) -m pytest tests

demo: $(STAMP)
	$(PY) -m evaluate paper --out $(RESULTS)

robustness: $(STAMP)
	$(PY) -m evaluate.robustness --out results/robustness-$(shell date +%Y%m%d-%H%M%S)

learned: $(STAMP)
	$(PY) -m evaluate learned --out results/learned-$(shell date +%Y%m%d-%H%M%S) --docs docs

bench: $(STAMP)
	$(PY) benchmarks/bench_env.py
	$(PY) benchmarks/bench_controllers.py
	$(PY) benchmarks/bench_train.py

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache
