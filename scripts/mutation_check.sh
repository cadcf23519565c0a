#!/usr/bin/env bash
# Mutation check of the test suite (issue 10); not part of CI, run by hand.
#
#   bash scripts/mutation_check.sh [--only ID,...] [--list] [--keep] [--fast]
#                                  [--check [--build]] [--no-baseline] [--tests REGEX]
#
# Each one-line fault of scripts/mutations.txt (an exact-string replacement
# that must be found exactly once) is applied in turn to a scratch copy of
# the repository ($MUTATION_SCRATCH, default /work/mutation_scratch), which is
# rebuilt incrementally with colcon; then the whole ctest suite runs and the
# file is restored.  The table (id, file, description, CAUGHT / SURVIVED /
# BUILD-FAILED, failing tests) is printed and written to
# $MUTATION_SCRATCH/mutation_report.md; per-mutation logs go to
# $MUTATION_SCRATCH/mutation_logs/.  Exit 0 only if every mutation is CAUGHT.
#
#   --list         list the mutations
#   --check        only check that every pattern applies to this repository (seconds)
#   --check --build  also build the scratch copy with each mutation (no tests;
#                  table in $MUTATION_SCRATCH/mutation_build_check.md)
#   --only A,B     run these mutations only
#   --fast         ctest --stop-on-failure (a caught mutation stops at its first failure)
#   --keep         keep the scratch workspace (left clean and built) so the next run is
#                  incremental; without it only the report and the logs remain
#   --no-baseline  skip the test run of the unmutated copy (run by default; it must pass,
#                  or --ignore-baseline-failures leaves its failing tests out of the verdicts)
#   --tests REGEX  run only the ctest tests matching REGEX
#   --scratch DIR  instead of $MUTATION_SCRATCH; a non-empty directory not made by this
#                  script is refused (the copy deletes what the repository does not have)
#
# Cost on 2 shared cores with make -j1 (MUTATION_JOBS=1): the first build of
# the scratch copy ~8-10 min, the baseline suite ~2-3 min, then per mutation
# ~20-40 s of incremental build (one file and the relinks) plus the suite
# (~2-3 min; --fast: until the first failing test).  All 21: ~1 h 10 min.
# Ctrl-C (or SIGTERM) ends the running build or ctest with everything it
# started, restores the mutated file and prints the partial table.
set -euo pipefail
# The pyenv python3 first on PATH cannot import rospy or SciPy; Debian's can.
export PATH=/usr/bin:/bin:/usr/sbin:/sbin:$PATH
exec /usr/bin/python3 "$(dirname "${BASH_SOURCE[0]}")/mutation_check.py" "$@"
