#!/usr/bin/env bash
# Paper's EE table: the six-way learner comparison and every baseline on 'paper' (EE, violation and operation-count tables).
source "$(dirname "$0")/_common.sh"
run_paper --experiments main
