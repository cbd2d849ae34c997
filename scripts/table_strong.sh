#!/usr/bin/env bash
# matd3-strong beside the paper's MATD3, loiter and the NLP on paper and two unseen
# layouts (user seeds 4 and 10) (policies trained on paper, rolled out without retraining), 5 seeds.
source "$(dirname "$0")/_common.sh"
run_paper --experiments strong
