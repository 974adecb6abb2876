# Set-up happens on first use: system libraries for open3d, .venv, torch 2.13.0 (CPU), the project.
# GPU=1 (`make setup GPU=1`, then `make test GPU=1`) installs a CUDA build of torch instead.
VENV  ?= .venv
PY    := $(VENV)/bin/python
GPU   ?= 0
STAMP := $(VENV)/.setup-stamp$(if $(filter 1,$(GPU)),-gpu,)

.PHONY: setup demo test bench clean

$(STAMP): pyproject.toml scripts/setup.sh
	GPU=$(GPU) bash scripts/setup.sh
	rm -f $(VENV)/.setup-stamp $(VENV)/.setup-stamp-gpu
	touch $(STAMP)

setup: $(STAMP)

demo: $(STAMP)
	$(PY) -m src.train pipeline experiment=demo run.name=demo

test: $(STAMP)
	$(PY) -m pytest tests -n auto --dist loadfile --durations=15

bench: $(STAMP)
	$(PY) benchmarks/bench_data.py
	$(PY) benchmarks/bench_seg.py
	$(PY) benchmarks/bench_grid.py

clean:
	rm -rf runs data_cache .pytest_cache
