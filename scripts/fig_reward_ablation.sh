#!/usr/bin/env bash
# Paper's reward-weight ablation: zeta_e = 0, zeta_c = 0, zeta_saf in {3, 5, 10, 15}.
source "$(dirname "$0")/_common.sh"
run_paper --experiments reward-ablation
