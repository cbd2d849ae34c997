# The paper setting in wind (SPEC 10), the closed-loop example of the README: identical to
# paper.yaml (same users, threats, fleet and episode) plus a disturbances: section, the
# quick profile's `wind-6` level (a steady 6 m/s wind toward +x, gusts of std 1 m/s).
# A disturbed scenario is scored only in closed loop:
#   python -m uavbench run loiter --scenario paper-windy --controller track
# Changelog: v1 - first version.
name: paper-windy
version: 1
description: "Paper setting in a steady 6 m/s wind toward +x with 1 m/s gusts (closed-loop example)"
seed: 1
area_m: {x: [0, 4000], y: [0, 4000]}
altitude_m: 300
threats:
  - {center: [550, 1200], radius_m: 500}
  - {center: [2250, 2500], radius_m: 950}
users:
  hotspots:
    - {center: [3224, 3081], std_m: 300, count: 63}
    - {center: [3239, 603], std_m: 300, count: 193}
    - {center: [909, 1145], std_m: 300, count: 50}
    - {center: [739, 3209], std_m: 300, count: 80}
  trapped: {count: 8}
  uniform: {count: 6}
uavs: {count: auto, max: 20, launch: [0, 0]}
episode: {slots: 100, slot_s: 0.3}
system: {}
disturbances:
  wind: {mean_mps: [6, 0], gust_sigma_mps: 1}
