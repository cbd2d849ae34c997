#!/usr/bin/env bash
# Paper's unseen-user test: MATD3/MADDPG trained on user seed 1, rolled out on seeds 4, 10, 11, 14, 17, 22, 27, 30.
source "$(dirname "$0")/_common.sh"
run_paper --experiments unseen-users
