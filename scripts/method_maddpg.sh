#!/usr/bin/env bash
# MADDPG, every variant, on every paper experiment.
source "$(dirname "$0")/_common.sh"
run_paper --methods maddpg
