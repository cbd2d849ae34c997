#!/usr/bin/env bash
# Paper's user-count sweep: K = 200, 400, 600 with M = 4 and Algorithm 2's M; K = 1500.
source "$(dirname "$0")/_common.sh"
run_paper --experiments user-sweep
