#!/usr/bin/env bash
# The test command (README "Tests", .ci/run): installs the Debian packages the tests need when
# they are missing, then runs pytest with the arguments given (e.g. -m "not workflow": the fast tier).
#   slurm-wlm, munge   tests/test_slurm.py starts a one-node Slurm of its own
#   chromium           tests/test_workflow.py opens `snakemake --report` in it, headless; tests/test_viewer.py the viewer
# Run it from the repository root with the project's venv active. pytest's exit status is the
# script's (exec): 5, no test collected, stays a failure.
set -euo pipefail
missing=()
{ [ -x /usr/sbin/slurmctld ] && [ -x /usr/sbin/slurmd ]; } || missing+=(slurm-wlm)
[ -x /usr/sbin/munged ] || missing+=(munge)
[ -x /usr/bin/chromium ] || missing+=(chromium)
if [ ${#missing[@]} -gt 0 ]; then
    sudo=$([ "$(id -u)" -eq 0 ] || echo sudo)
    echo "tests/run.sh: installing ${missing[*]} (Debian packages the tests need)" >&2
    $sudo apt-get update -qq
    $sudo env DEBIAN_FRONTEND=noninteractive DEBCONF_NOWARNINGS=yes \
        apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi
# Two workers (-n 2): the tests of the shared pipeline run go to one of them (conftest.SHARED_RUN),
# the others spread over both; a later -n on the command line wins (-n 0: one process).
exec python -m pytest -q -n 2 --dist loadgroup "$@"
