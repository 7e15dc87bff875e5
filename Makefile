# hmpo: every target runs inside the project's virtual environment (.venv).
# TORCH is a pip requirement: a GPU user can pick another build, e.g.
#   make test TORCH="torch==2.13.0 --index-url https://download.pytorch.org/whl/cu124"
PYTHON ?= python3
VENV ?= .venv
TORCH ?= torch==2.13.0
# The package's extras installed with it (viz: the Rerun viewer of `make view`; video: PyAV for
# the NTU reader's AVI frames; the tests of both run in CI; drop them with EXTRAS=dev,ray).
EXTRAS ?= dev,ray,viz,video
DATASET ?= demo
DATA_ROOT ?= data/demo
DEMO_ROOT ?= data/demo
WORKERS ?= 2
EXECUTOR ?= local
# The virtual robot of `make augment`: fetch, pr2, panda or a spec file (docs/robots.md);
# another robot than the Fetch gets its own manifest folder (data/manifests/demo-pr2, ...).
ROBOT ?= fetch
MANIFESTS ?= data/manifests/$(DATASET)$(if $(filter-out fetch,$(ROBOT)),-$(basename $(notdir $(ROBOT))),)
# The paper's full protocol is the default; the demo dataset gets the CPU-sized config.
CONFIG ?= $(if $(filter demo,$(DATASET)),demo,default)
FOLD ?= 0
VARIANT ?= hmpo
DEVICE ?= auto
TASKS ?= 48
PLAN_SEED ?= 0
PLAN_OUT ?= runs/plan_eval
PLAN_ARGS ?=
# make view: --sequence S, --frames A:B, --out FILE.rrd or --serve (default: spawn the viewer).
VIEW_ARGS ?=
# The demo's pretrained image encoders (make pretrain): their own sequences (another seed).
PRETRAIN_ROOT ?= data/demo_pretrain
PRETRAIN_MANIFESTS ?= data/manifests/demo_pretrain
PRETRAIN_SEQUENCES ?= 12
PRETRAIN_EPOCHS ?= 10
PRETRAIN_OUT ?= models/weights/demo_encoders.pt

PY := $(VENV)/bin/python
# The folders that pyproject.toml maps into the one import name `hmpo` (hmpo.pipeline, ...).
PACKAGE_DIRS := pipeline manifests renderers loaders models planner closedloop
HMPO := $(VENV)/bin/hmpo
STAMP := $(VENV)/.hmpo-installed
# make demo installs only what the demo runs (the NTU copy's AVIs need PyAV): not the test
# tools, Ray or Rerun, about 50 s less on a fresh machine; any other target adds the rest.
DEMO_EXTRAS ?= video
DEMO_STAMP := $(VENV)/.hmpo-installed-demo

.PHONY: venv test lint format demo demo-data inspect bench augment train eval plan-eval view pretrain clean

# After the install, numba's on-disk caches are dropped: they name the modules they were
# compiled in and are rebuilt on first use, so a renamed module never loads a stale one.
define install
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q $(TORCH)
	$(PY) -m pip install -q -e ".[$(1)]"
	find hmpo $(PACKAGE_DIRS) -path '*/__pycache__/*' -name '*.nb[ic]' -delete
endef

# The full install holds the demo's, so it stamps both.
$(STAMP): pyproject.toml Makefile
	$(call install,$(EXTRAS))
	touch $(DEMO_STAMP) $@

$(DEMO_STAMP): pyproject.toml Makefile
	$(call install,$(DEMO_EXTRAS))
	touch $@

venv: $(STAMP)

# import-linter finds a package's modules on disk: the view lays the folders out as the
# wheel does (hmpo/pipeline -> pipeline/, ...), with symlinks, for the layers contract in
# pyproject.toml (docs/architecture.md).
IMPORT_VIEW := build/import-view

lint: venv
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	rm -rf $(IMPORT_VIEW) && mkdir -p $(IMPORT_VIEW)/hmpo
	for f in hmpo/*; do ln -s "$(CURDIR)/$$f" $(IMPORT_VIEW)/hmpo/; done
	for d in $(PACKAGE_DIRS); do ln -s "$(CURDIR)/$$d" $(IMPORT_VIEW)/hmpo/$$d; done
	cd $(IMPORT_VIEW) && $(CURDIR)/$(VENV)/bin/lint-imports --no-cache $(CURDIR)/pyproject.toml

format: venv
	$(VENV)/bin/ruff format .
	$(VENV)/bin/ruff check --fix .

test: lint
	$(PY) -m pytest -q

demo-data: venv
	$(HMPO) demo-data --root $(DEMO_ROOT) --workers $(WORKERS)

# The demo end to end on the embedded default dataset: build, inspect, augment, train and
# evaluate every predictor, closed-loop planning, and runs/demo/REPORT.md.
demo: $(DEMO_STAMP)
	$(HMPO) demo --root $(DEMO_ROOT) --workers $(WORKERS)

# Reproduces models/weights/demo_encoders.pt from scratch (about 35 min on 2 cores): a
# pretraining demo dataset from seed 1, augmented, then one encoder per image channel trained
# on proxy tasks. The evaluated demo (seed 0) shares no sequence with it; hmpo eval checks.
pretrain: venv
	$(HMPO) demo-data --root $(PRETRAIN_ROOT) --seed 1 --sequences $(PRETRAIN_SEQUENCES) \
		--workers $(WORKERS)
	$(HMPO) augment --dataset demo --root $(PRETRAIN_ROOT) --out $(PRETRAIN_MANIFESTS) \
		--workers $(WORKERS)
	$(HMPO) pretrain --manifests $(PRETRAIN_MANIFESTS) --config demo --out $(PRETRAIN_OUT) \
		--epochs $(PRETRAIN_EPOCHS) $(if $(wildcard data/manifests/demo),--disjoint-from data/manifests/demo,)

inspect: venv
	$(HMPO) inspect --dataset $(DATASET) --root $(DATA_ROOT)

# The sampling-planner peer (pybullet-planning) is a bench-only dependency.
bench: venv
	$(PY) -m pip install -q -e ".[bench]"
	$(PY) -m bench.run

# Staged, restartable: reruns skip finished sequences; FORCE=1 redoes all.
augment: venv
	$(HMPO) augment --dataset $(DATASET) --root $(DATA_ROOT) --out $(MANIFESTS) \
		--workers $(WORKERS) --executor $(EXECUTOR) --robot $(ROBOT) $(if $(FORCE),--force,)

train: venv
	$(HMPO) train --manifests $(MANIFESTS) --config $(CONFIG) --fold $(FOLD) \
		--variant $(VARIANT) --device $(DEVICE)

eval: venv
	$(HMPO) eval --manifests $(MANIFESTS) --config $(CONFIG) --out runs/eval

# Closed loop: every planner x predictor configuration on the same seeded tasks; trains
# the predictors of the tasks' folds first when runs/train lacks them.
plan-eval: venv
	$(HMPO) plan-eval --manifests $(MANIFESTS) --config $(CONFIG) --out $(PLAN_OUT) \
		--tasks $(TASKS) --seed $(PLAN_SEED) --device $(DEVICE) --workers $(WORKERS) \
		$(if $(wildcard runs/eval/results.json),--tuned-from runs/eval/results.json,) $(PLAN_ARGS)

# One sequence of an augmented dataset in Rerun: images, mask, keypoints, the robot and
# person in 3D, joint angles and labels over time (hmpo view; the viz extra).
view: venv
	$(HMPO) view $(MANIFESTS) $(VIEW_ARGS)

clean:
	rm -rf runs .pytest_cache .ruff_cache
