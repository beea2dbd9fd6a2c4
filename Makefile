PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: run test test-slow reproduce bench studies estimation clean

$(PY):
	$(PYTHON) -m venv $(VENV)

$(STAMP): $(PY) pyproject.toml
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $(STAMP)

run: $(STAMP)
	$(PY) -m rcvsim run downhill_uturn

test: $(STAMP)
	$(PY) -m pytest -q

test-slow: $(STAMP)
	$(PY) -m pytest -q -m slow

reproduce: $(STAMP)
	$(PY) -m rcvsim reproduce --plant both

bench: $(STAMP)
	$(PY) -m rcvsim bench

# The built-in studies (docs/studies.md); a stopped one resumes where it stopped.
studies: $(STAMP)
	$(PY) -m rcvsim sweep scenarios/sweeps/sturn_noisy_seeds.yaml --out runs/studies/sturn_noisy_seeds
	$(PY) -m rcvsim sweep scenarios/sweeps/friction_map.yaml --out runs/studies/friction_map
	$(PY) -m rcvsim sweep scenarios/sweeps/uturn_sharpness_bicycle.yaml --out runs/studies/uturn_sharpness_bicycle
	$(PY) -m rcvsim sweep scenarios/sweeps/uturn_sharpness_mujoco.yaml --out runs/studies/uturn_sharpness_mujoco

# Issue 15: the EKF against the raw measurements on the noisy s-turn (docs/estimation.md); resumes
# where it stopped, then writes docs/estimation_table.md.
estimation: $(STAMP)
	OMP_NUM_THREADS=1 $(PY) -m rcvsim sweep scenarios/sweeps/sturn_noisy_ekf.yaml --out runs/studies/sturn_noisy_ekf --workers 1
	$(PY) tools/estimation_table.py

clean:
	rm -rf $(VENV) runs
