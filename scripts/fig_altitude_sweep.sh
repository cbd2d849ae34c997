#!/usr/bin/env bash
# Paper's altitude sweep: H = 100, 200, 250, 300 m.
source "$(dirname "$0")/_common.sh"
run_paper --experiments altitude-sweep
