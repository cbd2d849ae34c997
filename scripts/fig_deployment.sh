#!/usr/bin/env bash
# Paper's clustering figure and table: users, threat zones with margin, CKM vs TAKM centroids.
set -euo pipefail
cd "$(dirname "$0")/.."
mkdir -p reports/paper/figures
python -m uavbench deploy paper --plot reports/paper/figures/deployment.png
