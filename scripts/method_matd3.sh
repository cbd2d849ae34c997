#!/usr/bin/env bash
# MATD3, every variant (takm, preplace, random, ckm) on every paper experiment.
source "$(dirname "$0")/_common.sh"
run_paper --methods matd3
