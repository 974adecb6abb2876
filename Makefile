# Set-up happens on first use: system libraries for open3d, .venv, torch 2.13.0 (CPU), the project.
VENV  ?= .venv
PY    := $(VENV)/bin/python
STAMP := $(VENV)/.setup-stamp

.PHONY: setup demo test bench clean

$(STAMP): pyproject.toml scripts/setup.sh
	bash scripts/setup.sh
	touch $(STAMP)

setup: $(STAMP)

demo: $(STAMP)
	$(PY) -m src.train pipeline experiment=demo run.name=demo

test: $(STAMP)
	$(PY) -m pytest tests --durations=15

bench: $(STAMP)
	$(PY) benchmarks/bench_data.py
	$(PY) benchmarks/bench_seg.py
	$(PY) benchmarks/bench_grid.py

clean:
	rm -rf runs data_cache .pytest_cache
