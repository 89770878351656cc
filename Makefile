# Two commands set everything up on a fresh machine: `make bench` and `make test`.
PY      ?= python3.11
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed-stamp
EXTRAS  ?= dev,ray,marl-eval
#: marl-eval itself, without its requirements (pandas==1.4.4, neptune, jax: pyproject.toml's marl-eval extra says why)
MARL_EVAL := id-marl-eval==0.0.4
comma   := ,

.PHONY: venv venv-exact peers bench bench-full bench-env bench-plan test test-exact test-slow lint typecheck figures clean

# $(call make_venv,DIR,EXTRAS): a venv in DIR with the CPU torch, then the project (editable) with EXTRAS
define make_venv
	test -x $(1)/bin/python || $(PY) -m venv $(1)
	$(1)/bin/pip install -q --upgrade pip
	$(1)/bin/pip install -q torch==2.13.0
	$(1)/bin/pip install -q -e '.[$(2)]'
	touch $(1)/.installed-stamp
endef

venv: $(STAMP)

$(STAMP): pyproject.toml
	$(call make_venv,$(VENV),$(EXTRAS))
	$(BIN)/pip install -q --no-deps $(MARL_EVAL) || { rm -f $(STAMP); exit 1; }

# the paper's Tables 3-5 (bench/experiments/paper.toml): <= 45 min on 2 cores; resumable (rerun after a kill)
JOBS       ?= 2
BENCH_ARGS ?=
bench: venv
	$(BIN)/uavbench run paper --out results --jobs $(JOBS) $(BENCH_ARGS)
	$(BIN)/uavbench report paper --out results

# larger budgets, 10 seeds (bench/experiments/paper_full.toml); e.g. BENCH_ARGS="--backend ray --address auto"
bench-full: venv
	$(BIN)/uavbench run paper_full --out results/full --jobs $(JOBS) $(BENCH_ARGS)
	$(BIN)/uavbench report paper_full --out results/full

# the paper's studies, Figs 5-20 (bench/experiments/study_*.toml, bench/studies/): runs every study
# (~2 h on 2 cores; resumable: rerun after a kill), then writes results/figures/fig*.{png,csv} and
# results/STUDIES.md (and rewrites results/REPORT.md, which reads it); the figures are drawn even when some
# cells failed. `uavbench studies list` shows the cost.
# STUDIES="study_uavs study_lstm" runs a subset; BENCH_ARGS="--backend ray --address auto" runs on a cluster.
STUDIES ?=
figures: venv
	$(BIN)/uavbench studies run $(STUDIES) --out results --jobs $(JOBS) $(BENCH_ARGS); status=$$?; \
	$(BIN)/uavbench studies figures $(STUDIES) --out results && \
	$(BIN)/uavbench report paper --out results && exit $$status

# speed benchmarks (figures recorded in docs/speed.md, docs/rl.md and docs/evolutionary.md)
bench-env: venv
	$(BIN)/uavbench bench env --markdown

bench-plan: venv
	OMP_NUM_THREADS=1 $(BIN)/uavbench bench plan

# the peers of `uavbench bench env --peers` (jumanji with a CPU jax, pogema), each in its own venv
# (.venv-peers-jumanji, .venv-peers-pogema), pinned to the versions measured (bench/speed/peers/requirements-*.txt)
peers:
	bench/speed/peers/setup.sh $(PY)

test: venv
	$(BIN)/python -m pytest -q

test-slow: venv
	$(BIN)/python -m pytest -q -m slow

# The CP-SAT tests (tests/test_exact.py: they skip where ortools is missing, as in .venv): ortools 9.15 needs
# protobuf 6 and ray needs 7, so they run in a second venv with the project and ortools, without ray. The
# solver must import there, and a run that collects no test (pytest's exit 5) fails.
EXACT_VENV  := .venv-exact
EXACT_BIN   := $(EXACT_VENV)/bin
EXACT_STAMP := $(EXACT_VENV)/.installed-stamp

venv-exact: $(EXACT_STAMP)

$(EXACT_STAMP): pyproject.toml
	$(call make_venv,$(EXACT_VENV),dev$(comma)exact)

test-exact: venv-exact
	$(EXACT_BIN)/python -c "from planners.exact import have_cpsat; assert have_cpsat(), 'CP-SAT (ortools) does not import in $(EXACT_VENV)'"
	$(EXACT_BIN)/python -m pytest -q -p no:cacheprovider -rs tests/test_exact.py; rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "test-exact: no test ran" >&2; exit 1; fi; exit $$rc

lint: venv
	$(BIN)/ruff check envs planners bench tests
	$(BIN)/mypy

clean:
	rm -rf $(VENV) $(EXACT_VENV) .pytest_cache .mypy_cache
