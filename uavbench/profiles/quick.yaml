# The default of `python -m uavbench run-all`: every installed method on the paper
# scenario, on paper-accel (the same with an acceleration limit) and on one unseen user
# layout (user seed 4, the training fleet M = 4), 5 seeds, quick budgets, with the
# certified EE bounds of the three problems (paper and paper-accel share one). Learners
# train on the main scenarios and are rolled out on the unseen layout without
# retraining. A small closed-loop robustness experiment (3 seeds) flies loiter (replayed
# and tracked), GPSO (re-planning every slot), the SCA (receding horizon), MATD3 and
# matd3-strong through one level of each disturbance. Meant to end in under 10 minutes on 2 cores;
# README, "The quick report", has the one measured time (on a slow day) and its caveat.
name: quick
description: "Every method, paper + paper-accel + one unseen-user layout, 5 seeds, quick budgets"
budget: quick
seeds: [0, 1, 2, 3, 4]
experiments:
  - name: main
    methods: all
    scenarios: [paper, paper-accel]
    bounds: true
  - name: unseen-users
    methods: all
    bounds: true
    scenarios:
      - {scenario: paper, label: paper-u4, user_seed: 4, n_uavs: 4}
    method_config:
      matd3: {train_scenario: paper}
      maddpg: {train_scenario: paper}
      matd3-strong: {train_scenario: paper}
  - name: robustness
    closed_loop: true
    seeds: [0, 1, 2]
    methods:
      - {method: loiter, label: loiter-replay, controller: replay}
      - {method: loiter, label: loiter-track, controller: track}
      - gpso
      - {method: sca, label: sca-mpc}
      - matd3
      - matd3-strong
    scenarios:
      - {scenario: paper, label: calm, disturbance: none, level: 0}
      - {scenario: paper, label: wind-6, disturbance: wind, level: 6,
         overrides: {disturbances: {wind: {mean_mps: [6, 0], gust_sigma_mps: 1}}}}
      - {scenario: paper, label: gps-20, disturbance: gps, level: 20,
         overrides: {disturbances: {gps: {sigma_m: 20}}}}
      - {scenario: paper, label: users-1.5, disturbance: mobility, level: 1.5,
         overrides: {disturbances: {mobility: {speed_mps: 1.5}}}}
      - {scenario: paper, label: onoff-20, disturbance: activity, level: 20,
         overrides: {disturbances: {activity: {off_fraction: 0.2}}}}
      - {scenario: paper, label: popup, disturbance: popup, level: 1,
         overrides: {disturbances: {popup_threat: {center: [3240, 600], radius_m: 25, slot: 20}}}}
      - {scenario: paper, label: stm32h7, disturbance: compute, level: 9.6e8,
         overrides: {disturbances: {compute: {preset: stm32h7}}}}
