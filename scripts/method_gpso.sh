#!/usr/bin/env bash
# Method gpso on the paper experiments it takes part in (the paper profile's budgets and seeds).
source "$(dirname "$0")/_common.sh"
run_paper --methods gpso
