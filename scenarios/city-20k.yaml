# City scale (issue "Scale"): 10 km x 10 km, K = 20 000 users in eight Gaussian hotspots
# (std 250-500 m), 500 trapped inside the five threat zones and 500 uniform, the paper's
# channel, power and R_min. Algorithm 2 (TAKM, 3 restarts, bisection search of M) gives
# M = 129 UAVs (tests/test_scale.py, marked slow): about 155 users per UAV, where one UAV
# directly above its users could serve at most 826 at R_min. The paper's linear search
# (`python -m uavbench deploy city-20k --fleet-search linear`) gives M = 117: coverage is
# not monotone in M (docs/model.md, "City scale"). The whole-horizon solvers
# (NLP, SCA) refuse it by their memory estimate; PSO and the learners refuse a budget
# beyond max_link_evals; see docs/performance.md, "Scale".
# Changelog: v1 - first version.
name: city-20k
version: 1
description: "City scale: 10 km x 10 km, K = 20 000 users in eight hotspots, five threat zones"
seed: 1
area_m: {x: [0, 10000], y: [0, 10000]}
altitude_m: 300
threats:
  - {center: [2500, 7500], radius_m: 600}
  - {center: [6000, 5000], radius_m: 900}
  - {center: [8200, 1800], radius_m: 500}
  - {center: [1500, 2500], radius_m: 400}
  - {center: [7600, 8300], radius_m: 700}
users:
  hotspots:
    - {center: [1200, 8800], std_m: 350, count: 2200}
    - {center: [3600, 6200], std_m: 450, count: 3000}
    - {center: [4800, 8600], std_m: 300, count: 1800}
    - {center: [8800, 6200], std_m: 400, count: 2600}
    - {center: [3000, 1200], std_m: 500, count: 3200}
    - {center: [6200, 2200], std_m: 350, count: 2400}
    - {center: [9000, 9400], std_m: 250, count: 1300}
    - {center: [800, 4800], std_m: 400, count: 2500}
  trapped: {count: 500}
  uniform: {count: 500}
uavs: {count: auto, max: 300, launch: [0, 0]}
episode: {slots: 100, slot_s: 0.3}
system: {}
deploy: {restarts: 3, fleet_search: bisect}
