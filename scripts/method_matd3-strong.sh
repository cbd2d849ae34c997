#!/usr/bin/env bash
# matd3-strong (local observation, residual around loiter, safety shield, shared actor,
# four training layouts) on every paper experiment that runs it: strong, robustness,
# scaling and tune.
source "$(dirname "$0")/_common.sh"
run_paper --methods matd3-strong
