# grainlab: `make demo` runs the stack and a demo study; `make test` runs the whole suite.
# Both install what is missing (YADE, Redis, the .venv) on a Debian/Ubuntu machine.

PORT ?= $(or $(GRAINLAB_PORT),8000)
URL := http://127.0.0.1:$(PORT)
N ?= 10000
LAYER ?= 7.4 7.4 3.89
DURATION ?= 0.5
DEPOSITION ?= packed
RUNS ?= 3
PYTEST_ARGS ?=
# test files run on this many pytest-xdist processes, one file's tests together (they share its
# fixtures: a module's YADE layers are made once); half the suite waits on stacks, not on the cores
TEST_JOBS ?= 2

export GRAINLAB_PORT := $(PORT)

.PHONY: demo test test-budget up down status install migrate revision test-deps validate-triaxial validate-impact reliability fuzz goldens clean

install:
	@bin/stack install

# The database (GRAINLAB_DATABASE_URL, else var/grainlab.sqlite) to the code's schema revision;
# `make up` does it first. storage/MIGRATIONS.md says more.
migrate:
	@bin/stack migrate

# A new schema revision from what the models changed: make revision M="add attempts.resumed_from".
# Alembic compares the models with a scratch SQLite database at the head revision.
revision: install
	@test -n "$(M)" || { echo 'usage: make revision M="what the revision changes"' >&2; exit 2; }
	@scratch=$$(mktemp -d) && trap 'rm -rf "$$scratch"' EXIT && \
	  export GRAINLAB_DATA_DIR="$$scratch" GRAINLAB_DATABASE_URL="sqlite:///$$scratch/head.sqlite" && \
	  .venv/bin/python -m storage.migrate upgrade head && \
	  .venv/bin/python -m storage.migrate revision --autogenerate -m "$(M)"

up:
	@bin/stack up

down:
	@bin/stack down

status:
	@bin/stack status

demo: up
	@.venv/bin/grainlab --url $(URL) submit studies/demo-triaxial.yaml --wait
	@echo
	@echo "Dashboard: $(URL)/   (stop the stack with: make down)"

test-deps: install
	@bin/test-services

test: test-deps
	.venv/bin/python -m pytest -n $(TEST_JOBS) --dist loadfile $(PYTEST_ARGS)

# The whole suite with each test's wall and CPU time recorded, then the table per test file
# (tests/README.md); GNU time gives the totals of pytest and all its children.
test-budget: test-deps
	rm -rf var/test-budget
	GRAINLAB_TEST_BUDGET=var/test-budget /usr/bin/time -f "suite: %e s wall, %U s user, %S s system" \
	  .venv/bin/python -m pytest -n $(TEST_JOBS) --dist loadfile $(PYTEST_ARGS) || true
	.venv/bin/python -m tests.budget var/test-budget

# Run tests/reliability/ RUNS times against real processes and write the table in docs/reliability.md.
reliability: test-deps
	.venv/bin/python -m tests.reliability.report --runs $(RUNS)

# Schemathesis at length (tests/reliability/fuzz.py): every check, coverage, fuzzing and stateful
# links on an API-only stack (nothing runs YADE); its figures go into docs/reliability.md.
FUZZ_EXAMPLES ?= 200
FUZZ_SEED ?= 37
fuzz: test-deps
	.venv/bin/python -m tests.reliability.fuzz --examples $(FUZZ_EXAMPLES) --seed $(FUZZ_SEED) \
	  --phases examples,coverage,fuzzing,stateful

# Rewrite the golden records (tests/goldens/) from the cases tests/goldens/make.py defines: after a
# change that moves a figure and bumps the kind's physics_version (tests/README.md, "Golden records").
goldens: install
	.venv/bin/python -m tests.goldens.make

validate-triaxial: up
	.venv/bin/python -m validation.triaxial --url $(URL) --particles $(N)

validate-impact: up
	.venv/bin/python -m validation.impact --url $(URL) --layer $(LAYER) --duration $(DURATION) --deposition $(DEPOSITION)

clean: down
	rm -rf var/
