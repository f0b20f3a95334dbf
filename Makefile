# ROVTrack: the two commands a user needs.
#   make demo  -- set up .venv and run the paper reproduction (Examples 1 and 2) into results/
#   make test  -- set up .venv and run the linter and the whole test suite
#   make docs  -- add the docs extra to .venv and build the site (mkdocs build --strict) into site/
# torch is pinned to the CPU build 2.13.0 in the install step (any other spelling pulls a
# multi-GB CUDA build); the package metadata keeps a sane range.

PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-rovtrack
DOCS_STAMP := $(VENV)/.installed-rovtrack-docs
TORCH  := torch==2.13.0
STAMP_TIME := $(shell date +%Y%m%d-%H%M%S)
RESULTS ?= results/paper-$(STAMP_TIME)

.PHONY: test demo docs bench robustness learned lint venv clean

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

$(DOCS_STAMP): $(STAMP)
	$(PY) -m pip install --quiet -e ".[docs]" $(TORCH)
	touch $(DOCS_STAMP)

docs: $(DOCS_STAMP)
	NO_MKDOCS_2_WARNING=1 $(PY) -m mkdocs build --strict

demo: $(STAMP)
	$(PY) -m evaluate paper --out $(RESULTS)

robustness: $(STAMP)
	$(PY) -m evaluate robustness --out results/robustness-$(shell date +%Y%m%d-%H%M%S)

learned: $(STAMP)
	$(PY) -m evaluate learned --out results/learned-$(STAMP_TIME)
	$(PY) -m evaluate docs learned=results/learned-$(STAMP_TIME)

bench: $(STAMP)
	$(PY) benchmarks/bench_env.py
	$(PY) benchmarks/bench_controllers.py
	$(PY) benchmarks/bench_train.py

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache site
