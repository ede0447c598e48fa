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
	$(VENV)/bin/stsf demo --show examples/show/storyboard.toml

# Two workers (pytest-xdist), each test file in one of them; tests/conftest.py first compiles
# the numba kernels into their disk cache in two processes, so that the workers do not each
# compile them (issue 30). `make test TEST_WORKERS=0` runs the suite in this process.
TEST_WORKERS ?= 2
test: $(STAMP)
	$(PY) -m pytest -q -n $(TEST_WORKERS) --dist loadfile

test-slow: $(STAMP)
	$(PY) -m pytest -q -m slow

# mypy checks the hub and the typed modules of the harness; their imports are relative, so it
# runs from the folder above the checkout (whose name must be a Python identifier), reading the
# checkout as a namespace package.
TYPED := planners benchmarks/result_rows.py benchmarks/harness/sweep.py \
	benchmarks/instances/families.py benchmarks/instances/mapimport.py

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	@$(PY) -c "import sys; sys.exit(0 if '$(notdir $(CURDIR))'.isidentifier() else \
	  'make lint: mypy reads the checkout as a package named after its folder; rename \
	  $(notdir $(CURDIR)) to a Python identifier (e.g. stsf_toolkit)')"
	cd .. && $(CURDIR)/$(VENV)/bin/mypy --config-file $(CURDIR)/pyproject.toml \
	  $(addprefix $(notdir $(CURDIR))/,$(TYPED))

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
# with stop=limit (60 s) on paper, crossing, corridor and the vendored warehouse map, seeds
# 1-3, into benchmarks/results/rt-regret.csv (resumable): 126 runs, about 15 minutes.
bench-rt: $(STAMP)
	$(VENV)/bin/stsf bench-rt --seeds 3 --time-limit 60 -o benchmarks/results/rt-regret.csv

# ---------------------------------------------------------------------------- map benchmarks
# The public MovingAI maps and scenarios (not vendored: Paris_1_256 and random-64-64-20 are too
# big to ship); override with `make bench-maps MAPS=/path/to/maps`.
MAPS ?= ../shared/maps
STSF := $(VENV)/bin/stsf
MAP_RESULTS := benchmarks/results/maps-planners.csv

.PHONY: bench-import bench-maps bench-suite bench-lacam bench-shows bench-shows-tight bench-scale \
  bench-robust

# Import statistics on every map, both path modes: acyclic share, path length / shortest,
# import time (issue 8).
bench-import: $(STAMP)
	$(STSF) bench-import --maps $(MAPS) --robots 25,50,100,200 --scenarios 1-5 \
		--csv benchmarks/results/maps-import.csv

# stsf-1, stsf-n and cpsat (60 s) on every map import of bench-import (scenarios 1-5 or random
# pairs, N = 25..200 as far as the scenarios go); every plan verified. Resumable.
bench-maps: $(STAMP)
	for spec in empty-16-16:25,50,100:5 random-32-32-10:25,50,100,200:1 \
	            random-64-64-20:25,50,100,200:5 room-32-32-4:25,50,100,200:5 \
	            warehouse-10-20-10-2-1:25,50,100,200:5; do \
	  map=$${spec%%:*}; rest=$${spec#*:}; robots=$${rest%%:*}; seeds=$${rest##*:}; \
	  $(STSF) bench --planners stsf-1,stsf-n,cpsat --family movingai \
	    --param map=$(MAPS)/$$map.map --param "scen=$(MAPS)/$$map-random-{seed}.scen" \
	    --robots $$robots --seeds $$seeds --time-limit 60 --no-progress -o $(MAP_RESULTS) || exit 1; \
	done
	$(STSF) bench --planners stsf-1,stsf-n,cpsat --family movingai \
	  --param map=$(MAPS)/Paris_1_256.map --robots 25,50,100,200 --seeds 5 --time-limit 60 \
	  --no-progress -o $(MAP_RESULTS)

# Issue 9's comparison: stsf-lns and cpsat with stop=rt against stsf-n, stsf-k (300 iterations)
# and cpsat with a 120 s limit, on paper, crossing, corridor and map imports, seeds 1-5.
# Long (several hours on two cores); resumable.
SUITE_RESULTS := benchmarks/results/rt-suite.csv
SUITE_PLANNERS := --planners stsf-lns,stsf-n,stsf-k,cpsat --option stsf-k.iterations=300 \
	--option 'cpsat.stop="rt"' --time-limit 120 --seeds 5 --no-progress -o $(SUITE_RESULTS)
SUITE_LIMIT := --planners cpsat --time-limit 120 --seeds 5 --no-progress -o $(SUITE_RESULTS)
bench-suite: $(STAMP)
	for args in "--family paper --robots 30,60,120,240" "--family crossing --robots 20,40,80,160,240" \
	            "--family corridor --robots 30,60,120,240" \
	            "--family movingai --param map=$(MAPS)/warehouse-10-20-10-2-1.map --param scen=$(MAPS)/warehouse-10-20-10-2-1-random-{seed}.scen --robots 50,200" \
	            "--family movingai --param map=$(MAPS)/random-64-64-20.map --param scen=$(MAPS)/random-64-64-20-random-{seed}.scen --robots 100,300" \
	            "--family movingai --param map=$(MAPS)/room-32-32-4.map --param scen=$(MAPS)/room-32-32-4-random-{seed}.scen --robots 50,100" \
	            "--family movingai --param map=$(MAPS)/empty-16-16.map --param scen=$(MAPS)/empty-16-16-random-{seed}.scen --robots 100" \
	            "--family movingai --param map=$(MAPS)/random-32-32-10.map --param scen=$(MAPS)/random-32-32-10-random-1.scen --robots 100,200" \
	            "--family movingai --param map=$(MAPS)/Paris_1_256.map --robots 100,300"; do \
	  eval $(STSF) bench $$args $(SUITE_PLANNERS) || exit 1; \
	  eval $(STSF) bench $$args $(SUITE_LIMIT) || exit 1; \
	done

# Issue 14's comparison with LaCAM3: every row of $(PEERS)/lacam3-shared-maps.csv (the shared
# maps, their scenarios' first N agents), imported with the default congestion-aware paths and
# with endpoint-avoiding ones, solved by stsf-lns (defaults), every plan verified, LaCAM3's
# makespan as the reference column. 134 runs, about an hour on two cores; resumable.
PEERS ?= ../shared/peers
LACAM_RESULTS := benchmarks/results/maps-lacam.csv
LACAM_ROWS := warehouse-10-20-10-2-1:random:50,100,200:5 room-32-32-4:random:50,100,200:5 \
	random-64-64-20:random:100,200,300:5 empty-16-16:random:50,100:5 \
	random-32-32-10:random:50,100,200:1 Paris_1_256:pairs:100,300,1000:3
bench-lacam: $(STAMP)
	for paths in congestion avoid-endpoints; do \
	  for spec in $(LACAM_ROWS); do \
	    map=$${spec%%:*}; rest=$${spec#*:}; kind=$${rest%%:*}; rest=$${rest#*:}; \
	    robots=$${rest%%:*}; seeds=$${rest##*:}; \
	    $(STSF) bench --planners stsf-lns --family movingai --param map=$(MAPS)/$$map.map \
	      --param "scen=$(MAPS)/$$map-$$kind-{seed}.scen" --param paths=$$paths \
	      --robots $$robots --seeds $$seeds --time-limit 600 --no-progress \
	      --reference $(PEERS)/lacam3-shared-maps.csv -o $(LACAM_RESULTS) || exit 1; \
	  done; \
	done
	$(STSF) report $(LACAM_RESULTS) -o benchmarks/results/maps-lacam-report --formats png

# Issue 16's show transitions: grid -> sphere, sphere -> text, random -> torus and the return
# home (grid -> sphere -> text, then text -> grid to each drone's own take-off spot) at 100,
# 1,000 and 5,000 drones, with stsf-lns, stsf-n and the synchronized baseline (stsf-1 too at
# 5,000); the family's default spacing (sqrt(2) x the safety distance). bench-shows-tight runs
# the same at the earlier default, the safety distance + 0.5 m (3.5 m, take-off grid 5.25 m),
# where the return home of 5,000 has a precedence cycle and is left out. Resumable.
SHOW_RESULTS := benchmarks/results/shows.csv
SHOW_REPORT := benchmarks/results/shows-report
SHOW_SPACING :=
SHOW_GRID_SPACING :=
SHOW_HOME_AT_5000 := yes
comma := ,
SHOW_TRANSITIONS := "from=grid to=sphere" "from=sphere to=text" "from=random to=torus" \
	"history=grid,sphere from=text to=grid assignment=fixed"
SHOW_BIG_TRANSITIONS = "from=grid to=sphere" "from=random to=torus" "from=sphere to=text" \
	$(if $(SHOW_HOME_AT_5000),"history=grid$(comma)sphere from=text to=grid assignment=fixed")
SHOW_PARAMS = $(if $(SHOW_SPACING),--param spacing=$(SHOW_SPACING)) \
	$(if $(SHOW_GRID_SPACING),--param grid_spacing=$(SHOW_GRID_SPACING))
bench-shows: $(STAMP)
	for t in $(SHOW_TRANSITIONS); do \
	  params=$$(for kv in $$t; do printf ' --param %s' $$kv; done); \
	  $(STSF) bench --family show $$params $(SHOW_PARAMS) \
	    --planners stsf-lns,stsf-n,synchronized --robots 100,1000 --seeds 1 --time-limit 600 \
	    --jobs 1 --no-progress -o $(SHOW_RESULTS) || exit 1; \
	done
	for t in $(SHOW_BIG_TRANSITIONS); do \
	  params=$$(for kv in $$t; do printf ' --param %s' $$kv; done); \
	  $(STSF) bench --family show $$params $(SHOW_PARAMS) \
	    --planners synchronized,stsf-1,stsf-n,stsf-lns --robots 5000 --seeds 1 --time-limit 900 \
	    --jobs 1 --no-progress -o $(SHOW_RESULTS) || exit 1; \
	done
	$(STSF) report $(SHOW_RESULTS) -o $(SHOW_REPORT) --formats png

bench-shows-tight: $(STAMP)
	$(MAKE) bench-shows SHOW_SPACING=3.5 SHOW_GRID_SPACING=5.25 SHOW_HOME_AT_5000= \
	  SHOW_RESULTS=benchmarks/results/shows-tight.csv SHOW_REPORT=benchmarks/results/shows-tight-report

# Issue 27's scale benchmark: the default pipeline (import, stsf-lns, verify: each a process,
# timed whole with its peak memory) at 1,000, 3,000 and 10,000 robots on warehouse-20-40-10-2-2
# (LaCAM3's own 10,000-agent map), Paris_1_256 and den520d, random pairs in each map's largest
# region, next to LaCAM3 on the same pairs (10 s, then 60 s where unsolved). The maps are
# MovingAI's (not vendored: SCALE_MAPS is a directory of their .map files); LACAM is LaCAM3's
# main built from its public source as ../shared/peers/README.md describes. Resumable; hours.
SCALE_MAPS ?= $(MAPS)
LACAM ?=
SCALE_RESULTS := benchmarks/results/scale.csv
bench-scale: $(STAMP)
	$(STSF) bench-scale --maps-dir $(SCALE_MAPS) --robots 1000,3000,10000 \
	  $(if $(LACAM),--lacam $(LACAM)) --work stsf-scale -o $(SCALE_RESULTS)

# Issue 28's robustness benchmark: every row of $(PEERS)/lacam3-shared-maps.csv and the show
# family's four transitions at 100 and 1,000 drones, planned by stsf-lns, and LaCAM3's own plans
# in $(PEERS)/lacam3-plans; 1 %, 5 % and 20 % of the robots held 1-10 s, 10 seeds, policies
# clock, dependencies and reorder, every executed plan verified (on 1,000 robots the first two
# seeds), and once more with nobody held (rate 0: the execution of the plan as it is). Instances
# and plans are kept in $(ROBUST_PLANS) (not committed). Resumable; several hours on two cores.
# `stsf bench-robust --quick` is the smoke test.
ROBUST_RESULTS := benchmarks/results/robust.csv
ROBUST_PLANS ?= ../robust-plans
bench-robust: $(STAMP)
	$(STSF) bench-robust --maps $(MAPS) --reference $(PEERS)/lacam3-shared-maps.csv \
	  --lacam-plans $(PEERS)/lacam3-plans --plans $(ROBUST_PLANS) -o $(ROBUST_RESULTS)
	$(STSF) bench-robust --maps $(MAPS) --reference $(PEERS)/lacam3-shared-maps.csv \
	  --lacam-plans $(PEERS)/lacam3-plans --plans $(ROBUST_PLANS) --rates 0 --seeds 1 \
	  -o $(ROBUST_RESULTS)
	$(STSF) report $(ROBUST_RESULTS) -o benchmarks/results/robust-report --formats png
