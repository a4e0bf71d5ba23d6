# offroadlib: `make study` runs the whole study (quick profile), `make test` runs the test suite.
SHELL := /bin/bash
PY ?= python3
VENV := .venv
VPY := $(VENV)/bin/python
DATA ?= data
PROFILE ?= quick
OUT ?= runs/$(PROFILE)
STAMP := $(VENV)/.installed
# TORCH_INDEX: a PyTorch wheel index with the CUDA build of the SAME torch version as environment.txt pins,
# e.g. make venv TORCH_INDEX=https://download.pytorch.org/whl/cu126 (default: the pinned CPU wheel).
TORCH_INDEX ?=

.PHONY: venv sysdeps data study test test-fast lab notebooks bench clean

sysdeps:
	@if ! ldconfig -p 2>/dev/null | grep -q libusb-1.0.so.0; then \
	  echo "installing Debian package libusb-1.0-0 (needed by open3d)"; \
	  (apt-get install -y -qq libusb-1.0-0 >/dev/null 2>&1 || (apt-get update -qq >/dev/null && apt-get install -y -qq libusb-1.0-0 >/dev/null)) \
	    || { echo "error: could not install libusb-1.0-0; run: sudo apt-get install libusb-1.0-0" >&2; exit 1; }; \
	fi

$(STAMP): environment.txt pyproject.toml
	$(MAKE) sysdeps
	test -x $(VPY) || $(PY) -m venv $(VENV)
	$(VPY) -m pip install -q -r environment.txt
	$(VPY) -m pip install -q --no-deps --no-build-isolation -e .
	$(VPY) -m ipykernel install --sys-prefix --name python3 --display-name "offroadlib (.venv)" >/dev/null
	touch $(STAMP)

venv: $(STAMP)
	@if [ -n "$(TORCH_INDEX)" ] && [ "$$(cat $(VENV)/.torch_index 2>/dev/null)" != "$(TORCH_INDEX)" ]; then \
	  v=$$(sed -n 's/^torch==//p' environment.txt); \
	  echo "installing torch $$v from $(TORCH_INDEX) (the CUDA build of the pinned version)"; \
	  $(VPY) -m pip install -q --force-reinstall --index-url "$(TORCH_INDEX)" "torch==$$v" \
	    && echo "$(TORCH_INDEX)" > $(VENV)/.torch_index; \
	fi
	@$(VPY) -c "from offroadlib.device import gpu_warning; w = gpu_warning(); w and print(w)"

# Synthetic subsets A, B, C at the sizes the quick profile uses (generated once, never committed).
data: $(STAMP)
	$(VPY) -m offroadlib study --profile $(PROFILE) --only-data --data $(DATA)

study: $(STAMP)
	$(VPY) -m offroadlib study --profile $(PROFILE) --data $(DATA) --out $(OUT) $(ARGS)

test: $(STAMP)
	$(MAKE) sysdeps
	$(VPY) -m pytest -q --doctest-modules offroadlib tests $(ARGS)

# jupytext pairs notebooks/NN_name.py with notebooks/NN_name.ipynb (notebooks/jupytext.toml): edits in the
# lab are saved to both; `make notebooks` writes each .ipynb again clean from its .py (commit both).
lab: $(STAMP)
	$(VENV)/bin/jupyter lab notebooks

notebooks:
	$(VPY) -m offroadlib.study.pairing

bench: $(STAMP)
	$(VPY) -m offroadlib bench dense
	$(VPY) -m offroadlib bench train
	$(VPY) -m offroadlib bench bev

clean:
	rm -rf runs .pytest_cache
