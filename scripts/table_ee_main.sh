#!/usr/bin/env bash
# Paper's EE table: the six-way learner comparison and every baseline on 'paper' and 'paper-accel' (EE, gap, violation and operation-count tables).
source "$(dirname "$0")/_common.sh"
run_paper --experiments main
