# Set-up is two commands on a fresh machine: `make demo` and `make test`.
# Both create .venv (python3 -m venv) if it is missing and install the project into it.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp

.PHONY: demo test test-slow lint format bench-core bench-stsf bench-exact bench-rt clean baselines regression

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test,dask]'
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/stsf demo

test: $(STAMP)
	$(PY) -m pytest -q

test-slow: $(STAMP)
	$(PY) -m pytest -q -m slow

# mypy reads the modules it checks from [tool.mypy] in pyproject.toml. It cannot follow the
# package-dir mapping of the editable install, so it gets a link tree with the installed layout.
MYPY_SRC := $(VENV)/mypy-src

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	rm -rf $(MYPY_SRC) && mkdir -p $(MYPY_SRC)/stsf
	ln -s $(CURDIR)/stsf/*.py $(CURDIR)/stsf/py.typed $(MYPY_SRC)/stsf/
	for d in planners heuristics milp benchmarks; do ln -s $(CURDIR)/$$d $(MYPY_SRC)/stsf/$$d; done
	MYPYPATH=$(MYPY_SRC) $(VENV)/bin/mypy

format: $(STAMP)
	$(VENV)/bin/ruff format .
	$(VENV)/bin/ruff check --fix .

bench-core: $(STAMP)
	$(VENV)/bin/stsf bench-core --seeds 5 --robots 240,1000

# STSF speed (stsf-n at 240 robots, stsf-1 at 1000) and quality per family, seeds 1-5.
bench-stsf: $(STAMP)
	$(VENV)/bin/stsf bench-stsf --seeds 5

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache .hypothesis stsf-demo

# Quality regression (DESIGN §12): check plans against benchmarks/baselines/reference.json,
# or re-record the references deliberately after an intended planner change.
regression: $(STAMP)
	$(VENV)/bin/stsf baseline

baselines: $(STAMP)
	$(VENV)/bin/stsf baseline --refresh

# The exact planners at 12, 20, 40 and 80 robots of the paper family, 60 s each (DESIGN §9).
bench-exact: $(STAMP)
	$(VENV)/bin/stsf bench-exact --robots 12,20,40,80 --time-limit 60

# Oracle regret of the rt stopping rule (issue 9): stsf-n, stsf-lns and cpsat with stop=rt and
# with stop=limit (120 s) on paper, crossing, corridor and the vendored warehouse map, seeds
# 1-3, into bench-out/rt.csv (resumable); long: 126 runs, about an hour on two cores.
bench-rt: $(STAMP)
	$(VENV)/bin/stsf bench-rt --seeds 3 --time-limit 120 -o bench-out/rt.csv
