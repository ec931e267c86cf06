# Set-up and main jobs. Only Python 3.11 is needed: the venv is built from environment.lock.
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: test book lock benchmark clean-book train train-beside status games30 park-every side

# Two torch processes on two cores: OpenMP threads that spin while waiting starve the other process.
# Every job started from here waits passively (see README, "Sharing the two cores").
export OMP_WAIT_POLICY := PASSIVE

# A job beside the queue: one thread, and the lowest priority, so it runs on what the queue leaves idle (its
# env steps are single-threaded) rather than taking a core from it (running page, rule 2). Prefix your own
# with it: `make side CMD="python -m barrel_lib.book --only beyond_suite --no-html"`.
SIDE := OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 nice -n 19

# The lock is installed by uv (pinned in it): 28 s on a 2-core machine without a cache, where pip takes about
# 2.5 min. uv reads no pip.conf, so pip's find-links (where this machine keeps its CPU torch) are passed on;
# should uv fail, pip installs the lock as before.
FIND_LINKS = $(foreach d,$(shell $(PYTHON) -m pip config get global.find-links 2>/dev/null),--find-links $(d))
$(STAMP): environment.lock pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --no-deps $$(grep '^uv==' environment.lock)
	$(VENV)/bin/uv pip install --quiet --python $(PY) --no-deps $(FIND_LINKS) -r environment.lock \
	  || $(PY) -m pip install --quiet --no-deps -r environment.lock
	$(PY) -m pip install --quiet --no-deps --no-build-isolation -e .
	touch $(STAMP)

# Debian's Chromium for the page test (tests/test_book.py opens the built book headless).
CHROMIUM := /usr/bin/chromium
$(CHROMIUM):
	command -v chromium >/dev/null || { apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium; }

test: $(STAMP) $(CHROMIUM)
	OMP_NUM_THREADS=1 $(PY) -m pytest -q -n $(shell nproc) --dist loadfile --durations=15 tests

# Execute every notebook (papermill, reusing data/results/ for the shipped checkpoints) and build the site.
# QUICK=1: every notebook with tiny parameters into a temporary folder (minutes; data/results untouched).
book: $(STAMP)
	$(PY) -m barrel_lib.book $(if $(QUICK),--quick)

# The training queue: every unfinished cell in priority order, resumable; a second start refuses.
train: $(STAMP)
	$(PY) -m barrel_lib.train --all --save-every 20000

# The queue while one job runs beside it on a bf16 run (README, "Sharing the two cores", rule 5): one thread
# pinned to core 0; start the job under `taskset -c 1`, and `make train` again (after a save) when it ends.
train-beside: $(STAMP)
	OMP_NUM_THREADS=1 taskset -c 0 $(PY) -m barrel_lib.train --all --save-every 20000

# Tables 1 and 2's 30-game cells of GAMES as the one job beside the queue (running page, rule 2)
GAMES ?= MsPacman SpaceInvaders
games30: $(STAMP)
	$(SIDE) $(PY) -m barrel_lib.analysis.tables --episodes 30 $(GAMES)

# Park the queue's unfinished runs into data/partial every PARK_MINUTES beside `make train` (running page, rule 6):
# the working tree then holds a park at most that old; commit one park at the end of a session.
PARK_MINUTES ?= 30
park-every: $(STAMP)
	while sleep $$(( $(PARK_MINUTES) * 60 )); do $(SIDE) $(PY) -m barrel_lib.train --all --park; done

# Any command as the one job beside the queue (CMD's `python` is the venv's).
side: $(STAMP)
	PATH=$(CURDIR)/$(VENV)/bin:$$PATH $(SIDE) $(CMD)

status: $(STAMP)
	$(PY) -m barrel_lib.train --status

benchmark: $(STAMP)
	$(PY) -m benchmarks.train_throughput --adv

# Re-resolve the pinned set from requirements.in (needs network to the package registries).
lock:
	rm -rf /tmp/barrel-lock && $(PYTHON) -m venv /tmp/barrel-lock
	/tmp/barrel-lock/bin/pip install --quiet -r requirements.in
	{ echo "# Fully pinned environment (pip freeze --all of a venv built from requirements.in with Python 3.11)."; \
	  echo "# Regenerate: make lock"; /tmp/barrel-lock/bin/pip freeze --all --exclude-editable; } > environment.lock
