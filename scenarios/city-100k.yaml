# city-20k's layout with five times the users in every part (K = 100 000), for the cost
# curves (benchmarks/bench_scaling.py); TAKM with 2 restarts and the bisection search of
# M. See docs/performance.md, "Scale", for what runs on it and what refuses.
# Changelog: v1 - first version.
name: city-100k
version: 1
description: "City scale: 10 km x 10 km, K = 100 000 users in eight hotspots, five threat zones"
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
    - {center: [1200, 8800], std_m: 350, count: 11000}
    - {center: [3600, 6200], std_m: 450, count: 15000}
    - {center: [4800, 8600], std_m: 300, count: 9000}
    - {center: [8800, 6200], std_m: 400, count: 13000}
    - {center: [3000, 1200], std_m: 500, count: 16000}
    - {center: [6200, 2200], std_m: 350, count: 12000}
    - {center: [9000, 9400], std_m: 250, count: 6500}
    - {center: [800, 4800], std_m: 400, count: 12500}
  trapped: {count: 2500}
  uniform: {count: 2500}
uavs: {count: auto, max: 1000, launch: [0, 0]}
episode: {slots: 100, slot_s: 0.3}
system: {}
deploy: {restarts: 2, fleet_search: bisect}
