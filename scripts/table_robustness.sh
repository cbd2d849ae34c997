#!/usr/bin/env bash
# Closed-loop track: every method under wind, GPS noise, walking and switching users, a
# pop-up threat and two onboard compute rates (one table per disturbance + robustness.png).
source "$(dirname "$0")/_common.sh"
run_paper --experiments robustness
