#!/usr/bin/env bash
# Equal tuning budgets: every method tuned (16 trials, at most 4 h of trials each, on user
# layouts 2 and 3, seed 100), then its default and tuned budgets on held-out layouts.
source "$(dirname "$0")/_common.sh"
run_paper --experiments tune
