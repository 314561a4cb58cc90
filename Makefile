# The two set-up commands of the README.
#   make bench   install what is missing, run the quick suite on the embedded data, render the report into
#                reports/latest/ (ignored by git: the run leaves the tree as it was, so later suites stay clean)
#   make test    install what is missing, run the tests
VENV ?= $(if $(VIRTUAL_ENV),$(VIRTUAL_ENV),$(CURDIR)/.venv)
BIN := $(VENV)/bin
PYTEST_ARGS ?=
# test processes (pytest-xdist): one per core. worksteal: each process takes a contiguous share of the tests and
# an idle one takes half of what another has left, so one heavy file no longer sets the wall time (with loadfile
# it did); a file split between two processes builds its module fixtures in each. TEST_WORKERS=0 runs in this process
TEST_WORKERS ?= auto
XDIST = $(if $(filter 0,$(TEST_WORKERS)),,-n $(TEST_WORKERS) --dist worksteal)

.PHONY: bench test test-slow install install-test

install:
	@scripts/install.sh

install-test:
	@scripts/install.sh test

bench: install
	$(BIN)/bench run
	$(BIN)/bench report --out reports/latest
	@echo "MLflow store: $(CURDIR)/mlflow.db (browse: $(BIN)/mlflow ui --backend-store-uri sqlite:///$(CURDIR)/mlflow.db); report: $(CURDIR)/reports/latest/suite.md"

test: install-test
	$(BIN)/python -m pytest -m "not slow" $(XDIST) $(PYTEST_ARGS)

# pytest exits 5 when no test is marked slow: not a failure
test-slow: install-test
	$(BIN)/python -m pytest -m "slow" $(XDIST) $(PYTEST_ARGS); rc=$$?; [ $$rc -eq 0 ] || [ $$rc -eq 5 ]
