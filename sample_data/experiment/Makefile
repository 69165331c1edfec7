# A simulated identification experiment, stage by stage, through files.
#
#   trajectory ─► simulate (MCAP) ─► ingest ─► differentiate ─► regressor ─► solve ─► report
#   validation trajectory ─► simulate (same true robot) ─► predict / validate with the model
#
# Run `make` here (or `make -C sample_data/experiment` from the top); outputs go to $(OUT).
# Every target is a file with its real inputs as prerequisites, so `make` again does nothing
# and changing one setting or file re-runs only what depends on it. Stages write their outputs
# atomically and .DELETE_ON_ERROR removes the target of a failed recipe, so no half-written
# file is ever taken for done; no two recipes write the same file, so `make -j2` is safe.
#
# Variables (override on the command line, e.g. `make ROBOT=../robots/panda.urdf SEED=3`):

HERE := $(dir $(abspath $(lastword $(MAKEFILE_LIST))))

DYNID ?= dynid
ROBOT ?= $(HERE)../robots/ur5.urdf
OUT ?= out

# Trajectory: duration (s), optimizer budget and any other `dynid trajectory` option.
SEED ?= 1
VALIDATION_SEED ?= 2
DURATION ?= 20
TRAJECTORY_FLAGS ?= --max-evals 300

# Simulation: the true drive parameters (rotor inertia, viscous and Coulomb friction; a parameter
# file next to this Makefile, drives_<robot>.json, when there is one), truth perturbation (%),
# effort noise, friction smoothing, other `simulate` options.
DRIVES ?= $(wildcard $(HERE)drives_$(basename $(notdir $(ROBOT))).json)
PERTURB ?= 10
NOISE ?= 1%
COULOMB_EPS ?= 0.01
SIMULATE_FLAGS ?=

# Differentiation (Butterworth low-pass, zero-phase; empty CUTOFF: per joint from the spectrum of q)
# and the regressor's columns.
CUTOFF ?=
ORDER ?= 4
DECIMATE ?= 1
FRICTION ?= --friction viscous,coulomb
REGRESSOR_FLAGS ?= --coulomb tanh:$(COULOMB_EPS)
SOLVE_FLAGS ?= --weighting joint
# e.g. a quality gate: VALIDATE_FLAGS='--max-rel-error 5' fails the run (exit 3) above 5 %.
VALIDATE_FLAGS ?=

.DELETE_ON_ERROR:
.SUFFIXES:
.PHONY: all identification validation oneshot clean

all: identification validation oneshot
	@echo "report: $(abspath $(OUT)/report.html) (Markdown: $(abspath $(OUT)/report.md))"
	@echo "one-shot identify report: $(abspath $(OUT)/identify/report.html)"

identification: $(OUT)/report.html $(OUT)/report.md
validation: $(OUT)/validation.json $(OUT)/prediction.csv
oneshot: $(OUT)/identify/model.json

$(OUT)/trajectory.csv: $(ROBOT)
	$(DYNID) trajectory $(ROBOT) -o $@ --duration $(DURATION) --seed $(SEED) $(TRAJECTORY_FLAGS)

$(OUT)/validation_trajectory.csv: $(ROBOT)
	$(DYNID) trajectory $(ROBOT) -o $@ --duration $(DURATION) --seed $(VALIDATION_SEED) $(TRAJECTORY_FLAGS)

# The truth (identification.truth.json) is written before the log, in the same recipe.
$(OUT)/identification.mcap: $(OUT)/trajectory.csv $(ROBOT) $(DRIVES)
	$(DYNID) simulate $(ROBOT) $< -o $@ $(if $(DRIVES),--truth $(DRIVES)) --perturb $(PERTURB) --seed $(SEED) --torque-noise $(NOISE) \
	    --coulomb-eps $(COULOMB_EPS) $(SIMULATE_FLAGS)

# The validation log runs the very same true robot (--truth) on another trajectory and noise draw.
$(OUT)/validation.mcap: $(OUT)/validation_trajectory.csv $(OUT)/identification.mcap $(ROBOT)
	$(DYNID) simulate $(ROBOT) $< -o $@ --truth $(OUT)/identification.truth.json --seed $(VALIDATION_SEED) \
	    --torque-noise $(NOISE) --coulomb-eps $(COULOMB_EPS) $(SIMULATE_FLAGS)

$(OUT)/log.csv: $(OUT)/identification.mcap $(ROBOT)
	$(DYNID) ingest $(ROBOT) $< -o $@

$(OUT)/states.csv: $(OUT)/log.csv $(ROBOT)
	$(DYNID) differentiate $(ROBOT) $< -o $@ $(if $(CUTOFF),--cutoff $(CUTOFF)) --order $(ORDER) --decimate $(DECIMATE)

$(OUT)/regressor.npz: $(OUT)/states.csv $(ROBOT)
	$(DYNID) regressor $(ROBOT) $< -o $@ $(FRICTION) $(REGRESSOR_FLAGS) --seed $(SEED)

$(OUT)/model.json: $(OUT)/regressor.npz
	$(DYNID) solve $< -o $@ $(SOLVE_FLAGS)

$(OUT)/report.html: $(OUT)/model.json
	$(DYNID) report $< -o $@

$(OUT)/report.md: $(OUT)/model.json
	$(DYNID) report $< -o $@

# The same identification in one command (ingest → differentiate → regressor → solve → report).
# identify writes model.json last, so it stands for the whole folder.
$(OUT)/identify/model.json: $(OUT)/identification.mcap $(ROBOT)
	$(DYNID) identify $(ROBOT) $< -o $(dir $@) $(if $(CUTOFF),--cutoff $(CUTOFF)) --order $(ORDER) --decimate $(DECIMATE) \
	    $(FRICTION) $(REGRESSOR_FLAGS) --seed $(SEED) $(SOLVE_FLAGS)

$(OUT)/prediction.csv: $(OUT)/model.json $(OUT)/validation.mcap $(ROBOT)
	$(DYNID) predict $(ROBOT) $(OUT)/model.json $(OUT)/validation.mcap -o $@

# validate prints its table as JSON on stdout; if it fails (or is interrupted) make deletes
# the half-written target (.DELETE_ON_ERROR).
$(OUT)/validation.json: $(OUT)/model.json $(OUT)/validation.mcap $(ROBOT)
	$(DYNID) validate $(ROBOT) $(OUT)/model.json $(OUT)/validation.mcap --json $(VALIDATE_FLAGS) > $@

clean:
	rm -rf $(OUT)
