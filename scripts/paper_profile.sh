#!/usr/bin/env bash
# The whole paper profile into one store, resumable: finished jobs are skipped, so run it
# again after an interruption. Every experiment but tune first, because run-all runs a
# profile's tunings before any of its jobs and tune's take up to 4 h per method; then tune.
# Extra arguments go to both run-alls, e.g. scripts/paper_profile.sh --jobs 2
source "$(dirname "$0")/_common.sh"
run_paper --experiments main,unseen-users,threats-2,user-sweep,altitude-sweep,reward-ablation,robustness,strong,scaling "$@"
run_paper --experiments tune "$@"
