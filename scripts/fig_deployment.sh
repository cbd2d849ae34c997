#!/usr/bin/env bash
# Paper's clustering figure and table: users, threat zones with margin, CKM vs TAKM centroids.
set -euo pipefail
cd "$(dirname "$0")/.."
mkdir -p runs/paper/figures
python -m uavbench deploy paper --plot runs/paper/figures/deployment.png
