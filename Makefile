# The README's two set-up commands are `make serve` and `make test`; both work from nothing on a fresh machine.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
HOST   ?= 127.0.0.1
PORT   ?= 8000
# Debian libraries open3d needs to import headless (measured: libusb-1.0-0; libgl1/libegl1/libgomp1 for its GL/OMP).
APT_PACKAGES := libusb-1.0-0 libgl1 libegl1 libgomp1

.PHONY: serve test lint format bench system-deps clean container-engine container-flags image compose-up compose-down

system-deps:
	@missing=""; for p in $(APT_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  if [ "$$(id -u)" = 0 ]; then SUDO=""; else SUDO="sudo"; fi; \
	  echo "installing Debian packages:$$missing"; \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq $$missing; \
	fi

$(BIN)/.installed: pyproject.toml | system-deps
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e .
	touch $@

$(BIN)/.installed-dev: pyproject.toml | system-deps
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[dev]'
	touch $(BIN)/.installed $@

serve: $(BIN)/.installed
	$(BIN)/uvicorn --factory app.main:create_app --host $(HOST) --port $(PORT)

lint: $(BIN)/.installed-dev
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

format: $(BIN)/.installed-dev
	$(BIN)/ruff check --fix .
	$(BIN)/ruff format .

test: lint
	$(BIN)/python -m pytest

# Benchmarks write JSON under reports/ (they use ../shared/data when present, a synthetic frame otherwise).
bench: $(BIN)/.installed-dev
	$(BIN)/python -m benchmarks.features
	$(BIN)/python -m benchmarks.detect
	$(BIN)/python -m benchmarks.train

# Issue #13's long checks (minutes each), as benchmarks: none is part of `make test`.
.PHONY: fuzz memory loadtest
fuzz: $(BIN)/.installed-dev
	$(BIN)/python -m benchmarks.fuzz
memory: $(BIN)/.installed-dev
	$(BIN)/python -m benchmarks.memory
# LOAD_URL=http://127.0.0.1:8000 loads a running stack (e.g. `make compose-up`) instead of two uvicorn workers.
loadtest: $(BIN)/.installed-dev
	$(BIN)/python -m benchmarks.load $(if $(LOAD_URL),--url $(LOAD_URL))

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache

# --- The container image and the compose stack (README, "Container and compose") ---
# The engine: docker when its daemon answers (a docker CLI without a daemon does not count), else podman.
ENGINE ?= $(shell if docker info >/dev/null 2>&1; then echo docker; elif command -v podman >/dev/null 2>&1; then echo podman; fi)
IMAGE ?= grasp-rectangle-service:latest
LB_IMAGE ?= grasp-rectangle-lb:latest
# The official base, unless deploy/podman-base.sh made the local one (for machines that reach no image registry).
BASE_IMAGE ?= $(shell $(ENGINE) image inspect localhost/python-bookworm >/dev/null 2>&1 && echo localhost/python-bookworm || echo python:3.11-slim-bookworm)
# The datasets the stack's /train may read, mounted read-only at /data (an empty folder when there are none).
DATA_DIR ?= $(if $(wildcard ../shared/data),../shared/data,deploy/no-data)
LB_PORT ?= 8000
TOOLS := .venv-tools
ifeq ($(ENGINE),podman)
# runc: crun fails on these machines' cgroups (v1). --format docker: an OCI image would drop the HEALTHCHECK.
# The host's CA bundle, when there is one, for pip behind a TLS-inspecting proxy.
HOST_CA ?= /etc/ssl/certs/ca-certificates.crt
ENGINE_FLAGS ?= --runtime runc
BUILD_FLAGS ?= --format docker --network host \
  $(if $(wildcard $(HOST_CA)),-v $(abspath $(HOST_CA)):/run/host-ca.crt:ro --build-arg PIP_CERT=/run/host-ca.crt)
# podman 4.3 as root asks for RLIMIT_NOFILE 1048576 (and, with nofile given, NPROC 1048576); where the engine may not
# raise a hard limit that fails with "error setting rlimit type 7: operation not permitted". Both within bounds:
# the host's hard nofile limit, and the 32768 processes podman allows itself.
NOFILE := $(shell n=$$(ulimit -Hn); if [ "$$n" = unlimited ] || [ "$$n" -gt 1048576 ]; then n=1048576; fi; echo $$n)
RUN_FLAGS ?= --ulimit nofile=$(NOFILE):$(NOFILE) --ulimit nproc=32768:32768
COMPOSE = $(TOOLS)/bin/podman-compose --podman-args '$(ENGINE_FLAGS)' --podman-run-args '$(RUN_FLAGS)'
COMPOSE_TOOL := $(TOOLS)/bin/podman-compose
else
COMPOSE = $(ENGINE) compose
COMPOSE_TOOL :=
endif
COMPOSE_ENV = GRASP_IMAGE=$(IMAGE) GRASP_LB_IMAGE=$(LB_IMAGE) BASE_IMAGE=$(BASE_IMAGE) GRASP_DATA_DIR=$(DATA_DIR) \
  LB_PORT=$(LB_PORT)

container-engine:
	@test -n "$(ENGINE)" || { echo "no container engine: a docker daemon, or podman (apt-get install podman runc)"; exit 1; }

image: container-engine
	$(ENGINE) $(ENGINE_FLAGS) build $(BUILD_FLAGS) --build-arg BASE_IMAGE=$(BASE_IMAGE) -t $(IMAGE) .
	$(ENGINE) $(ENGINE_FLAGS) build $(BUILD_FLAGS) --build-arg BASE_IMAGE=$(BASE_IMAGE) -t $(LB_IMAGE) \
	  -f deploy/lb.Dockerfile deploy

$(TOOLS)/bin/podman-compose:
	$(PYTHON) -m venv $(TOOLS)
	$(TOOLS)/bin/python -m pip install -q 'podman-compose>=1.1'

compose-up: image $(COMPOSE_TOOL)
	$(COMPOSE_ENV) $(COMPOSE) up -d
	@echo "the stack answers on http://127.0.0.1:$(LB_PORT) once /ready is 200 (make compose-down stops it)"

# The model_store volume is kept (its models and jobs); `$(ENGINE) volume rm grasp_model_store` drops it.
compose-down: container-engine $(COMPOSE_TOOL)
	$(COMPOSE_ENV) $(COMPOSE) down

# The settings above as NAME=value lines, for tests/test_container.py and deploy/measure.py.
container-flags: container-engine
	@echo 'ENGINE=$(ENGINE)'
	@echo 'ENGINE_FLAGS=$(ENGINE_FLAGS)'
	@echo 'BUILD_FLAGS=$(strip $(BUILD_FLAGS))'
	@echo 'RUN_FLAGS=$(RUN_FLAGS)'
	@echo 'BASE_IMAGE=$(BASE_IMAGE)'

# --- The robot side (issue #14): a simulated Baxter in its own venv, talking to the service over HTTP ---
# robosuite needs numpy < 2 and an exact MuJoCo while the service uses numpy 2, hence a second venv. `--no-deps`
# first: a plain `pip install robosuite` pulls the GUI opencv-python over the headless one. MUJOCO_GL=egl renders
# headless on Mesa (osmesa did not work). pyproject's `sim` extra lists the same pins; this recipe is what runs.
SIM_VENV := .venv-sim
SIM_BIN  := $(SIM_VENV)/bin
SIM_PINS := mujoco==3.3.7 "numpy<2" numba scipy mink==0.0.5 "qpsolvers[quadprog]" Pillow termcolor tqdm h5py \
  opencv-python-headless==4.11.0.86 httpx
export MUJOCO_GL ?= egl
SIM_EPISODES ?= 30
SIM_SEED ?= 0
# robot: the robot chooses among the service's top 20 from its own depth frame; service: the service's own best.
SIM_SELECTION ?= robot

.PHONY: sim-venv demo sim-report sim-collect sim-clutter
# sim-collect: where the simulated trials go (a dataset folder, outside the repository), which seeds, how many tries
# (the defaults make the shipped model's trials, seeds 2000–2119, 6 tries each).
SIM_DATA ?= ../sim-data/baxter-sim
SIM_COLLECT_SEED ?= 2000
SIM_COLLECT_EPISODES ?= 120
SIM_TRIES ?= 6

$(SIM_VENV)/.installed: | system-deps
	test -x $(SIM_BIN)/python || $(PYTHON) -m venv $(SIM_VENV)
	$(SIM_BIN)/python -m pip install -q --upgrade pip
	$(SIM_BIN)/python -m pip install -q --no-deps robosuite==1.5.2
	$(SIM_BIN)/python -m pip install -q $(SIM_PINS)
	MUJOCO_GL=egl $(SIM_BIN)/python -c "import robosuite, mujoco, numpy; assert numpy.__version__ < '2'"
	touch $@

# `make test` tries this first; when it fails (no network, no EGL) the sim tests skip and say why.
sim-venv:
	-$(MAKE) $(SIM_VENV)/.installed

# The whole loop on a fresh machine: the service on the default model, the simulated Baxter and the client.
demo: $(BIN)/.installed $(SIM_VENV)/.installed
	$(SIM_BIN)/python -m clients.robot_client --spawn-service --episodes 3 --seed $(SIM_SEED) \
	  --selection $(SIM_SELECTION) --out build/sim-demo

# The report's figures: $(SIM_EPISODES) seeded episodes from seed $(SIM_SEED), written to reports/sim/.
sim-report: $(BIN)/.installed $(SIM_VENV)/.installed
	$(SIM_BIN)/python -m clients.robot_client --spawn-service --episodes $(SIM_EPISODES) --seed $(SIM_SEED) \
	  --selection $(SIM_SELECTION) --out reports/sim
# Cluttered tables to clear (clients/baxter_sim/clutter.py): $(SIM_EPISODES) tables of $(SIM_OBJECTS) objects from
# seed $(SIM_SEED), the service's own pose, summary_clutter.json and a PNG per table in $(SIM_CLUTTER_OUT).
SIM_OBJECTS ?= 3
SIM_CLUTTER_OUT ?= build/sim-clutter-$(SIM_OBJECTS)
sim-clutter: $(BIN)/.installed $(SIM_VENV)/.installed
	$(SIM_BIN)/python -m clients.robot_client --spawn-service --objects-per-scene $(SIM_OBJECTS) \
	  --episodes $(SIM_EPISODES) --seed $(SIM_SEED) --selection service --out $(SIM_CLUTTER_OUT)
# Simulated trials as a training dataset (clients/baxter_sim/collect.py): then
# `python -m app.training --dataset $(D)/cornell … --dataset $(SIM_DATA)`.
sim-collect: $(BIN)/.installed $(SIM_VENV)/.installed
	$(SIM_BIN)/python -m clients.baxter_sim.collect --spawn-service --seed $(SIM_COLLECT_SEED) \
	  --episodes $(SIM_COLLECT_EPISODES) --tries $(SIM_TRIES) --out $(SIM_DATA)
# An added prerequisite of the `test` rule above (make merges them): the sim venv, best effort.
test: sim-venv

# --- The shipped default model, from what the repository and ../shared hold (issues #31, #32) ---
# Five steps, each deterministic on one machine: (1) the recipe on Cornell + Jacquard alone (`grasp-forest-base`,
# a scratch store); (2) the simulated Baxter tries that model's grasps (seeds 2000–2119, 6 tries each, the requests
# sending the `rethink_electric` preset, as v0007's trials were made) into a dataset of trials; (3) the recipe on
# Cornell + Jacquard + those trials (`grasp-forest-recipe`, the scratch store); (4) the simulated Baxter tries that
# model's candidates spread over its top 20, the requests sending its fingers' true span, seeds 2200–2259 and
# 2260–2319 by two collectors, 4 tries each (as v0009's were made: reports/studies/true_span/); both collections
# with the simulated fingers ranged as robosuite ranges them (--finger-ranges robosuite, as v0009's tries were made;
# the simulator's default became Baxter's own span afterwards, reports/studies/baxter_span_paired/);
# (5) the same recipe again, with the execution stage fitted on (4)'s trials (its forest is (3)'s, fingerprint for
# fingerprint), published as the next version of `grasp-forest` in $(MODEL_STORE). Another processor's BLAS
# kernels may train another model (README, Models). The service's settings adopted after v0009's tries were made
# stay off while collecting (MODEL_COLLECT_ENV), as they were then: the fingers' volume veto
# (GRASP_FINGER_VOLUME_VETO, app/core/finger_volume.py), the across-offset veto (GRASP_ACROSS_OFFSET_VETO), the
# split fallback (GRASP_SPLIT_WHEN_ALL_VETOED) and the centre offsets measured on pieces (GRASP_PIECE_CENTRES), each
# on by default; with any of them the service offers other candidates, so the tries, and the model trained on them,
# would differ.
.PHONY: model
MODEL_DATA ?= ../shared/data
MODEL_BUILD ?= build/model
MODEL_STORE ?= model_store
MODEL_SEED ?= 0
MODEL_DATASETS = --dataset $(MODEL_DATA)/cornell --dataset $(MODEL_DATA)/jacquard --dataset $(MODEL_DATA)/jacquard-more
SIM_SPREAD_SEEDS ?= 2200 2260
SIM_SPREAD_EPISODES ?= 60
SIM_SPREAD_TRIES ?= 4
MODEL_COLLECT_ENV = GRASP_FINGER_VOLUME_VETO=false GRASP_ACROSS_OFFSET_VETO=false GRASP_SPLIT_WHEN_ALL_VETOED=false GRASP_PIECE_CENTRES=false
model: $(BIN)/.installed $(SIM_VENV)/.installed
	rm -rf $(MODEL_BUILD)
	$(BIN)/python -m app.training $(MODEL_DATASETS) --store $(MODEL_BUILD)/store --name grasp-forest-base \
	  --seed $(MODEL_SEED) --no-cv --quiet
	$(MODEL_COLLECT_ENV) GRASP_MODEL_STORE_DIR=$(abspath $(MODEL_BUILD)/store) GRASP_MODEL_NAME=grasp-forest-base \
	  $(SIM_BIN)/python -m clients.baxter_sim.collect --spawn-service --seed $(SIM_COLLECT_SEED) \
	  --episodes $(SIM_COLLECT_EPISODES) --tries $(SIM_TRIES) --gripper rethink_electric --finger-ranges robosuite \
	  --out $(MODEL_BUILD)/baxter-sim
	$(BIN)/python -m app.training $(MODEL_DATASETS) --dataset $(MODEL_BUILD)/baxter-sim \
	  --store $(MODEL_BUILD)/store --name grasp-forest-recipe --seed $(MODEL_SEED) --no-cv --quiet
	for seed in $(SIM_SPREAD_SEEDS); do \
	  $(MODEL_COLLECT_ENV) GRASP_MODEL_STORE_DIR=$(abspath $(MODEL_BUILD)/store) \
	  GRASP_MODEL_NAME=grasp-forest-recipe $(SIM_BIN)/python -m clients.baxter_sim.collect --spawn-service --pick spread \
	  --seed $$seed --episodes $(SIM_SPREAD_EPISODES) --tries $(SIM_SPREAD_TRIES) --finger-ranges robosuite \
	  --out $(MODEL_BUILD)/baxter-spread-$$seed \
	  || exit 1; done
	$(BIN)/python -m app.training $(MODEL_DATASETS) --dataset $(MODEL_BUILD)/baxter-sim \
	  $(foreach seed,$(SIM_SPREAD_SEEDS),--execution-trials $(MODEL_BUILD)/baxter-spread-$(seed)) \
	  --store $(MODEL_STORE) --seed $(MODEL_SEED) --no-cv --quiet

# --- The synthetic data engine (synth/, issue #33): labelled RGB-D grasp datasets rendered with MuJoCo ---
# Its own venv, beside the service's (it never imports app): MuJoCo renders headless with MUJOCO_GL=egl (exported
# above); pybullet is installed for the ~1000 meshes under pybullet_data/random_urdfs (bullet never runs) and
# robosuite, with --no-deps, for its objects' meshes and textures (read as files, never imported). The pins that
# decide a dataset's bytes are mujoco, pybullet and robosuite; dataset.json records the rest.
# `make synth SYNTH_FRAMES=N SYNTH_OUT=DIR [SYNTH_SEED=S]`; SYNTH_ARGS passes more (`python -m synth --help`).
SYNTH_VENV := .venv-synth
SYNTH_BIN  := $(SYNTH_VENV)/bin
SYNTH_PINS := mujoco==3.3.7 "numpy>=1.26,<3" pybullet==3.2.7 tqdm tifffile opencv-python-headless pillow distributed \
  threadpoolctl
SYNTH_FRAMES ?= 100
SYNTH_OUT ?= ../synth-data/synth
SYNTH_SEED ?= 0
SYNTH_ARGS ?=

.PHONY: synth synth-venv
$(SYNTH_VENV)/.installed: | system-deps
	test -x $(SYNTH_BIN)/python || $(PYTHON) -m venv $(SYNTH_VENV)
	$(SYNTH_BIN)/python -m pip install -q --upgrade pip
	$(SYNTH_BIN)/python -m pip install -q $(SYNTH_PINS)
	$(SYNTH_BIN)/python -m pip install -q --no-deps robosuite==1.5.2
	$(SYNTH_BIN)/python -c "import mujoco, pybullet_data, tqdm, tifffile, cv2, distributed, threadpoolctl"
	touch $@

# `make test` tries this first; when it fails (no network) the engine's MuJoCo tests skip and say why.
synth-venv:
	-$(MAKE) $(SYNTH_VENV)/.installed

synth: $(SYNTH_VENV)/.installed
	$(SYNTH_BIN)/python -m synth --frames $(SYNTH_FRAMES) --out $(SYNTH_OUT) --seed $(SYNTH_SEED) $(SYNTH_ARGS)
# An added prerequisite of the `test` rule (make merges them): the engine's venv, best effort.
test: synth-venv
