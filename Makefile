# Two entry points: `make demo` (main job on the built-in data) and `make test`.
# Each creates .venv when it is missing.
PYTHON ?= python3.11
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test lint bench fuzz studies chromium clean-venv

$(STAMP): pyproject.toml constraints.txt
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	# torch first: the pinned CPU build, never a multi-GB CUDA build
	$(BIN)/pip install --quiet torch==2.13.0
	$(BIN)/pip install --quiet -c constraints.txt -e '.[test]'
	touch $(STAMP)

REALDATA ?= ../shared/realdata
# The paper's budget (150 epochs, early stopping); `make demo DEMO_EPOCHS=10` is the quick version
DEMO_EPOCHS ?= 150
# The two 4+7 networks train in mixed precision where the CPU runs bfloat16 natively (about 2x per
# step there, float32 elsewhere; README "The two commands"); DEMO_PRECISION=float32 trains all as the paper
DEMO_PRECISION ?= auto
DEMO_PARAMS := --param stft3dcnn-4+7.precision=$(DEMO_PRECISION) --param stt3dcnn.precision=$(DEMO_PRECISION)

# The main job: every registered detector, paper protocol EXP2 (train poses 1-3, test pose 4) on the
# built-in simulated dataset, then the real-contact protocol on the real Franka trials.
demo: $(STAMP)
	$(BIN)/compare simulate
	$(BIN)/compare run --detectors all --protocol exp2 --jobs 2 --max-epochs $(DEMO_EPOCHS) $(DEMO_PARAMS) \
	  --out reports/exp2
	test -f build/real-static/dataset.json || \
	  $(BIN)/compare import $(REALDATA)/tactileGestureDetection_configuration1 --out build/real-static
	$(BIN)/compare run --detectors all --protocol real-contact --data build/real-static --jobs 2 \
	  --max-epochs $(DEMO_EPOCHS) $(DEMO_PARAMS) --out reports/real-contact
	@echo "reports: reports/exp2/report.html and reports/real-contact/report.html"

test: $(STAMP) chromium
	$(BIN)/python -m pytest -q

# Lint and type check (pyproject.toml: [tool.ruff], [tool.mypy]); mypy finds the package through a link named
# contactbench, since the repository root is the package
TYPECHECK := build/typecheck
lint: $(STAMP)
	$(BIN)/ruff check .
	mkdir -p $(TYPECHECK) && ln -sfn $(CURDIR) $(TYPECHECK)/contactbench
	$(BIN)/mypy

# Debian's Chromium renders report.html in a test (the HTML report must really display)
chromium:
	@command -v chromium >/dev/null 2>&1 || { apt-get update -qq && apt-get install -y -qq chromium >/dev/null; }

# Property-based fuzzing of every reader and the CLI with many examples per property (CI runs 25)
FUZZ_EXAMPLES ?= 10000
fuzz: $(STAMP)
	rm -f build/fuzz-outcomes.json
	CONTACTBENCH_FUZZ_EXAMPLES=$(FUZZ_EXAMPLES) CONTACTBENCH_FUZZ_LOG=build/fuzz-outcomes.json \
	  $(BIN)/python -m pytest -q -p no:cacheprovider tests/test_fuzz.py
	@cat build/fuzz-outcomes.json

# The generalisation studies (motion, poses, locations, robots) and their summary page
studies: $(STAMP)
	$(BIN)/compare study all --realdata $(REALDATA) --out reports/studies
	@echo "studies: reports/studies/index.html"

bench: $(STAMP)
	$(BIN)/python -m pytest -q benchmarks --benchmark-only

clean-venv:
	rm -rf $(VENV)
