#!/usr/bin/env bash
# Paper's second threat set: (1000, 2200) r = 800, (2800, 1500) r = 600.
source "$(dirname "$0")/_common.sh"
run_paper --experiments threats-2
