# Two set-up commands: `make demo` (the main job on built-in synthetic data) and `make test`.
# Each creates .venv when missing and installs the project into it.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
export NO_ALBUMENTATIONS_UPDATE := 1
export PYTHONHASHSEED := 0

.PHONY: demo test test-slow bench bench-domain install clean

$(STAMP): pyproject.toml constraints.txt
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -c constraints.txt -e '.[dev]'
	touch $(STAMP)

install: $(STAMP)

# Simulate the quickstart data (when missing), train AdvSeg-Net on it (both phases), evaluate the best
# model on held-out sweeps (composites on held-out real backgrounds) and print a summary (about 7 min on 2 cores, up to twice that on slower CPUs: README).
demo: $(STAMP)
	$(PY) scripts/demo.py paths.output_dir=outputs/quickstart

test: $(STAMP)
	$(PY) -m pytest -q

test-slow: $(STAMP)
	$(PY) -m pytest -q -m slow || test $$? -eq 5  # exit 5 would mean no test is marked slow

# Timings (about 1 h 20 min on a 2-core AVX2-only CPU, then bench_demo's whole demos); each script rewrites its whole
# benchmarks/<name>.md and .json, keeping the "## Commentary" section.
bench: $(STAMP)
	$(PY) scripts/bench_data.py
	$(PY) scripts/bench_pipeline.py
	$(PY) scripts/bench_train.py
	$(PY) scripts/bench_infer.py --threads 2 --repeats 5
	$(PY) scripts/bench_overhead.py
	$(PY) scripts/bench_predict.py --repeats 2
	$(PY) scripts/bench_tune.py
	$(PY) scripts/bench_demo.py

# Experiments that train models (hours on 2 cores; finished runs under outputs/ are reused).
bench-domain: $(STAMP)
	$(PY) scripts/bench_domain.py
	$(PY) scripts/bench_fewshot.py
	$(PY) scripts/bench_realism.py

clean:
	rm -rf outputs .pytest_cache
