#!/usr/bin/env bash
# Method nlp on the paper experiments it takes part in (paper budget, 3 seeds).
source "$(dirname "$0")/_common.sh"
run_paper --methods nlp
