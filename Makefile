# twmr: the two commands of the README, and what they need.
# `make paper` runs the paper's scenario end to end; `make test` runs every test.
# Both create the virtual environment on first use (ROS 2 Jazzy from pinned PyPI wheels).

VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
OUT    ?= runs/paper

.PHONY: paper test bench lint venv clean

venv: $(STAMP)

$(STAMP): setup.py setup.cfg package.xml
	python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[wheels,test,cluster,fast,tune,mujoco]'
	touch $(STAMP)

paper: $(STAMP)
	$(VENV)/bin/twmr run --out $(OUT)
	$(VENV)/bin/twmr report $(OUT)

test: $(STAMP)
	$(PY) -m pytest -q test

lint: $(STAMP)   # also part of `make test` (test/test_lint.py)
	$(PY) -m pytest -q test/test_lint.py test/test_layout.py

bench: $(STAMP)
	$(VENV)/bin/twmr bench

clean:
	rm -rf $(VENV) runs build install log *.egg-info
