PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
# Exact versions of everything installed (tools/lock.py); `make lock` refreshes it.
LOCK := requirements/lock.txt
PIP_LOCKED := $(PY) -m pip install --quiet -c $(LOCK)
RUN_STAMP := $(VENV)/.installed-run
TEST_STAMP := $(VENV)/.installed-test
# `make test-latest` and `make lock`: the newest versions pyproject.toml allows, in a venv of their own.
LATEST := .venv-latest
LATEST_PY := $(LATEST)/bin/python
# The generated documents, by the target that regenerates each (docs/README.md lists them).
# They run two at a time (one core each); docs-bench runs after them, alone, since it times.
DOCS := docs-reproduction docs-delays-bicycle docs-delays-mujoco docs-recorded-tracks docs-recorded-loggers \
        docs-conditioning docs-opendrive docs-estimation docs-estimation-real docs-studies docs-bounds docs-headline \
        docs-identify docs-four-wheel-steering
STUDIES := sturn_noisy_seeds friction_map uturn_sharpness_bicycle uturn_sharpness_mujoco

.PHONY: run test test-slow test-latest lock reproduce bench studies estimation docs $(DOCS) docs-bench clean

$(PY):
	$(PYTHON) -m venv $(VENV)

# What running needs: the runtime dependencies only (no test extra, no Ray). The project's own
# bytecode is compiled here, as pip compiles a wheel's at install and does not an editable
# install's: where PYTHONDONTWRITEBYTECODE is set (containers, CI images) no process would ever
# write it, and every one, a sweep's fork server included, compiled ~150 modules from source
# (0.1 s of the server's start, measured in stop 39).
$(RUN_STAMP): $(PY) pyproject.toml $(LOCK)
	$(PIP_LOCKED) --upgrade pip
	$(PIP_LOCKED) -e .
	$(PY) -m compileall -q rcvsim mpc
	touch $(RUN_STAMP)

$(TEST_STAMP): $(RUN_STAMP)
	$(PIP_LOCKED) -e '.[test]'
	touch $(TEST_STAMP)

run: $(RUN_STAMP)
	$(PY) -m rcvsim run downhill_uturn

test: $(TEST_STAMP)
	$(PY) -m ruff check --no-cache .
	$(PY) -m pytest -q

test-slow: $(TEST_STAMP)
	$(PY) -m pytest -q -m slow

# The fast suite on the newest versions the ranges allow, without the lock: a registry change
# shows here, named (tools/lock.py diff prints what moved), before users meet it.
test-latest:
	rm -rf $(LATEST)
	$(PYTHON) -m venv $(LATEST)
	$(LATEST_PY) -m pip install --quiet --upgrade pip
	$(LATEST_PY) -m pip install --quiet -e '.[test,bench]'
	$(LATEST_PY) tools/lock.py diff --python $(LATEST_PY) --lock $(LOCK)
	$(LATEST_PY) -m pytest -q

# Refresh the lock, only when the fast suite passes on the newest versions.
lock: test-latest
	$(LATEST_PY) tools/lock.py write --python $(LATEST_PY) --out $(LOCK)

reproduce: $(TEST_STAMP)
	$(PY) -m rcvsim reproduce --plant both

bench: $(TEST_STAMP)
	$(PIP_LOCKED) -e '.[bench]'
	$(PY) -m rcvsim bench

# The built-in studies (docs/studies.md); a stopped one resumes where it stopped.
studies: $(TEST_STAMP)
	$(PY) -m rcvsim sweep scenarios/sweeps/sturn_noisy_seeds.yaml --out runs/studies/sturn_noisy_seeds
	$(PY) -m rcvsim sweep scenarios/sweeps/friction_map.yaml --out runs/studies/friction_map
	$(PY) -m rcvsim sweep scenarios/sweeps/uturn_sharpness_bicycle.yaml --out runs/studies/uturn_sharpness_bicycle
	$(PY) -m rcvsim sweep scenarios/sweeps/uturn_sharpness_mujoco.yaml --out runs/studies/uturn_sharpness_mujoco

# Issue 15: the EKF against the raw measurements on the noisy s-turn (docs/estimation.md); resumes
# where it stopped, then writes docs/estimation_table.md.
estimation: $(TEST_STAMP)
	OMP_NUM_THREADS=1 $(PY) -m rcvsim sweep scenarios/sweeps/sturn_noisy_ekf.yaml --out runs/studies/sturn_noisy_ekf --workers 1
	$(PY) tools/estimation_table.py

# Every generated document, made anew from this checkout (commit first: each names its commit).
docs: $(TEST_STAMP)
	$(MAKE) -j2 $(DOCS)
	$(MAKE) docs-bench

docs-reproduction: $(TEST_STAMP)
	$(PY) -m rcvsim reproduce --plant both --out docs --quiet

docs-delays-bicycle: $(TEST_STAMP)
	$(PY) tools/real_vehicle_delays.py

docs-delays-mujoco: $(TEST_STAMP)
	$(PY) tools/real_vehicle_delays.py --plant mujoco

docs-recorded-tracks: $(TEST_STAMP)
	$(PY) tools/recorded_tracks.py --tracks tuning check --workers 1

docs-four-wheel-steering: $(TEST_STAMP)
	$(PY) tools/four_wheel_steering.py --workers 1

docs-recorded-loggers: $(TEST_STAMP)
	$(PY) tools/recorded_tracks.py --tracks loggers --speeds 5 10 --workers 1 --out docs/recorded_tracks_loggers.md

docs-conditioning: $(TEST_STAMP)
	$(PY) tools/conditioning_comparison.py

# Issue 27: identify the model on the MuJoCo car (its manoeuvre traces are not kept), then the
# MPCs with it against the thesis's parameters.
docs-identify: $(TEST_STAMP)
	rm -rf docs/identify/mujoco
	$(PY) -m rcvsim identify --plant mujoco --out docs/identify/mujoco
	rm -rf docs/identify/mujoco/runs
	OMP_NUM_THREADS=1 $(PY) tools/identified_gap.py --model docs/identify/mujoco/model.yaml --out docs/identified_gap.md
	OMP_NUM_THREADS=1 $(PY) tools/identify_roll_prediction.py --model docs/identify/mujoco/model.yaml \
	  --out docs/identify_roll_prediction.md

docs-opendrive: $(TEST_STAMP)
	OMP_NUM_THREADS=1 $(PY) tools/opendrive_runs.py

# The EKF study from scratch (a resumed sweep could keep rows of older code), then its table.
docs-estimation: $(TEST_STAMP)
	rm -rf runs/docs/sturn_noisy_ekf
	OMP_NUM_THREADS=1 $(PY) -m rcvsim sweep scenarios/sweeps/sturn_noisy_ekf.yaml --out runs/docs/sturn_noisy_ekf --workers 1 --quiet
	$(PY) tools/estimation_table.py --sweep runs/docs/sturn_noisy_ekf

# Issue 23: the EKF with the real IMU on sturn_noisy, banked_sturn and the downhill u-turn (MuJoCo,
# 20 seeds each, 240 runs at one worker), from scratch, then docs/estimation_real_imu.md.
REAL_IMU_SWEEPS := sturn_noisy banked_sturn downhill_uturn
docs-estimation-real: $(TEST_STAMP)
	for sweep in $(REAL_IMU_SWEEPS); do \
	  rm -rf runs/docs/real_imu_$$sweep && \
	  OMP_NUM_THREADS=1 $(PY) -m rcvsim sweep scenarios/sweeps/real_imu_$$sweep.yaml --out runs/docs/real_imu_$$sweep --workers 1 --quiet || exit 1; \
	done
	git rev-parse --short=12 HEAD > runs/docs/real_imu_COMMIT
	$(PY) tools/estimation_real_table.py

# The studies from scratch, their tables and figures copied into docs/studies/<name>/.
docs-studies: $(TEST_STAMP)
	for study in $(STUDIES); do \
	  rm -rf runs/docs/$$study && \
	  $(PY) -m rcvsim sweep scenarios/sweeps/$$study.yaml --out runs/docs/$$study --workers 1 --quiet && \
	  mkdir -p docs/studies/$$study && \
	  cp runs/docs/$$study/results.csv runs/docs/$$study/summary.csv runs/docs/$$study/summary.md \
	     runs/docs/$$study/*.png docs/studies/$$study/ || exit 1; \
	done
	$(PY) tools/friction_map_table.py

docs-headline: $(TEST_STAMP)
	$(PY) tools/headline_figure.py

docs-bounds: $(TEST_STAMP)
	$(PY) -m rcvsim.inputs.bounds > docs/bounds.md.tmp && mv docs/bounds.md.tmp docs/bounds.md

# With the bench extra (cvxpy, pinned in the lock), so the cvxpy goals are measured.
docs-bench: $(TEST_STAMP)
	$(PIP_LOCKED) -e '.[bench]'
	$(PY) -m rcvsim bench --out docs/bench.json

clean:
	rm -rf $(VENV) $(LATEST) runs
