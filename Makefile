# Two entry points on a fresh machine: `make demo` and `make test`. Each creates .venv on first use.
PY      ?= python3.11
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed
export MUJOCO_GL ?= egl
# Some machines set PYTHONDONTWRITEBYTECODE=1: then every process (each test's subprocess, each Ray
# worker) compiles torch, ray and mujoco's Python from source again, about 10 s of CPU a process.
unexport PYTHONDONTWRITEBYTECODE

APT_PACKAGES := libegl1 libgl1-mesa-dri libegl-mesa0

.PHONY: demo test system-deps clean

system-deps:
	@missing=""; for p in $(APT_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  echo "installing system packages:$$missing"; \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq $$missing; \
	fi

$(STAMP): pyproject.toml constraints.txt
	$(MAKE) system-deps
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	# torch is pinned first so that nothing can pull a CUDA build. --no-compile: byte-compiling every
	# module of torch and ray up front took half the install; Python compiles what it imports, once.
	$(BIN)/pip install -q --no-compile -c constraints.txt torch==2.13.0
	$(BIN)/pip install -q --no-compile -c constraints.txt -e '.[test]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/stablegrasp demo --objects suspension --seed 0 --out runs/demo --json runs/demo/summary.json

# The type check runs beside the suite, and the suite on two workers: most of its wall time is waiting
# (Ray starting, subprocesses), not computing.
test: $(STAMP)
	$(BIN)/lint-imports
	$(BIN)/mypy & types=$$!; \
	$(BIN)/python -m pytest -n 2 --dist loadgroup; tests=$$?; \
	wait $$types || exit 1; exit $$tests

clean:
	rm -rf $(VENV) runs

# The target-grasping table in the README (0.6.0's runs; suspension's ours, 0.7.0's): every set, ours
# and VPG, each trained until its greedy curve (100 scenes every 500 actions) converges or 5000
# actions, then 200 evaluation episodes
# (about 15 minutes a run on one core; the runs are Ray tasks, one per core, so give it the cores or
# the hours; resumable: run it again after a kill). Then scripts/publish_benchmark.sh.
.PHONY: benchmark
benchmark: $(STAMP)
	$(BIN)/stablegrasp benchmark --out runs/benchmark --objects suspension teeth ycb blocks --variants ours vpg --steps 5000 --episodes 200 --eval-every 500 --eval-episodes 100 --until-converged --quiet
