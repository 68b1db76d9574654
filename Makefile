# Two commands for a new user: `make demo` and `make test`. Both install what they need.
SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
# `.python-version` selects Python 3.12 through pyenv where pyenv is present.
PYTHON ?= $(shell command -v python3.12 || command -v python3)
STAMP := $(VENV)/.installed
# The legged-manipulator simulator; `--no-deps` because its metadata pins numpy<2 (see pyproject.toml).
ROBOSUITE := robosuite==1.5.2

.PHONY: install system-deps test demo benchmarks bench bench-sims clean

install: $(STAMP)

$(STAMP): pyproject.toml
	@$(MAKE) --no-print-directory system-deps
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[test]"
	$(PY) -m pip install --quiet --no-deps $(ROBOSUITE)
	@touch $(STAMP)

# FFmpeg's shared libraries let torchcodec decode videos; MuJoCo renders headless through EGL.
system-deps:
	@if ! ldconfig -p | grep -q libavutil || ! ldconfig -p | grep -q libEGL.so.1; then \
		if [ "$$(id -u)" = 0 ]; then \
			echo "Installing system packages: ffmpeg, libegl1"; \
			apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq ffmpeg libegl1 >/dev/null; \
		else \
			echo "Please install the system packages ffmpeg and libegl1 (e.g. sudo apt-get install ffmpeg libegl1)."; exit 1; \
		fi; \
	fi

# Two workers, one per core, each test file on one worker (its module fixtures are built once), and
# one thread per process: two workers with a thread per core each would oversubscribe the cores.
TEST_WORKERS ?= 2

test: install
	MUJOCO_GL=egl HF_HUB_OFFLINE=1 OMP_NUM_THREADS=1 $(PY) -m pytest -q -n $(TEST_WORKERS) --dist loadfile --durations=10

demo: install
	HF_HUB_OFFLINE=1 $(PY) examples/demo.py

# The closed-loop benchmark (hours; not part of CI): record, train, evaluate, rewrite BENCHMARKS.md.
# `make bench MODEL=decowam_stage1 PERTURBATIONS=` runs one model alone (about two hours on a 2-core CPU);
# `TASK=PickPlaceNear-v0 DEMOS=40` the task from nearly one layout, `DEMONSTRATIONS=recovery`
# demonstrations that show a lost grasp and the expert's new attempt, `DEMONSTRATIONS=pushed` the base
# pushed off its way to the docking pose and driven back, `DEMONSTRATIONS=dock_error` the expert docking
# off its docking pose and grasping from there, `DEMONSTRATIONS=pushed_docked` the base pushed once,
# before or just after it docked, `DEMONSTRATIONS=pushed_no_pauses` the pushed ones without the expert's
# pauses, `DEMONSTRATIONS=pushed_dock_error_no_pauses` those with imperfect docks as well;
# `SCHEDULE=cosine` decays DECOWAM's learning rate. Every model is also
# evaluated with the base pushed and with the cube taken (Table VII(b)); `PERTURBATIONS=` skips those.
# `BENCH_ARGS` passes more options (`--stage1-steps 15000`, `--set 'image_size=[96,256]'`, `--data DIR`).
MODEL ?= decowam,act,diffusion
TASK ?= PickPlaceShort-v0
DEMOS ?= 80
DEMONSTRATIONS ?= clean
SCHEDULE ?= constant
PERTURBATIONS ?= base,cube
BENCH_ARGS ?=
bench: install
	MUJOCO_GL=egl HF_HUB_OFFLINE=1 $(PY) benchmarks/closed_loop.py --task $(TASK) --demos $(DEMOS) --models $(MODEL) \
		--demonstrations $(DEMONSTRATIONS) --schedule $(SCHEDULE) \
		--perturbations '$(PERTURBATIONS)' $(BENCH_ARGS)

# DECOWAM, ACT and Diffusion Policy on LeRobot's simulators from the same expert demonstrations:
# `make bench-sims SIM=pusht` or `SIM=aloha` (ALOHA transfer_cube) trains and evaluates every model
# beside the mean action; `SIM_MODELS=act` adds one model's row to a table; `SMOKE=1` checks the
# pipeline in minutes.
SIM ?= pusht
SIM_MODELS ?=
bench-sims: install
	MUJOCO_GL=egl HF_HUB_OFFLINE=1 $(PY) benchmarks/lerobot_sims.py --sim $(SIM) --eval-workers 2 --eval-chunk 20 \
		$(if $(SIM_MODELS),--models $(SIM_MODELS)) $(if $(SMOKE),--smoke)

benchmarks: install
	$(PY) benchmarks/bench_inference.py
	$(PY) benchmarks/bench_stage2.py

clean:
	rm -rf $(VENV) outputs .pytest_cache
