#!/usr/bin/env bash
# City scale: every method on city-20k (Algorithm 2: M = 129); NLP, SCA and the paper-budget
# MATD3 refuse up front, the rest run. Cost curves: python benchmarks/bench_scaling.py.
source "$(dirname "$0")/_common.sh"
run_paper --experiments scaling
