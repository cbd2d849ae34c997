# The qualification set of `paper` (docs/results.md, "The standard profile"): the
# paper's headline comparison at the paper's budgets, 5 seeds, sized to about 2.5 hours
# on 2 cores (`run-all --profile standard --dry-run` prints its core-hours). What is in
# it, and why:
# - main: every method of the paper's comparison on `paper` (the learners from the
#   TAKM start) and matd3-strong; 5 seeds. The bulk of the cost: per seed a MATD3
#   training (about 855 core-s), a MADDPG training (1195), matd3-strong (315), a GPSO
#   and an OPSO episode (about 160 each); the NLP and the SCA solve once (their plans do
#   not depend on the seed).
# - main-accel: `paper-accel` for the methods whose plan is cheap there (hover, loiter,
#   the NLP, the SCA); the PSOs and the learners would double the profile.
# - unseen-users: two unseen layouts, the policies of `main` reused (no retraining).
# - robustness: one level of each disturbance, 3 seeds, with the replayed loiter plan,
#   the SCA's MPC and matd3-strong (its policy from `main`).
# Left out (the full `paper` profile has them): the other MATD3 / MADDPG starts, the
# threat, user and altitude sweeps, the reward ablation, scaling and tuning.
name: standard
description: "The paper's comparison at the paper's budgets, 5 seeds (a qualification set of paper)"
budget: paper
seeds: [0, 1, 2, 3, 4]
experiments:
  - name: main
    scenarios: [paper]
    bounds: true
    methods:
      - hover
      - loiter
      - gpso
      - opso
      - nlp
      - sca
      - {method: matd3, label: matd3-takm, config: {init: takm}}
      - {method: maddpg, label: maddpg-takm, config: {init: takm}}
      - matd3-strong
  - name: main-accel
    scenarios: [paper-accel]
    bounds: true
    methods: [hover, loiter, nlp, sca]
  - name: unseen-users
    bounds: true
    methods:
      - hover
      - loiter
      - {method: matd3, label: matd3-takm, config: {init: takm, train_scenario: paper}}
      - {method: maddpg, label: maddpg-takm, config: {init: takm, train_scenario: paper}}
      - {method: matd3-strong, config: {train_scenario: paper}}
    scenarios:
      - {scenario: paper, label: paper-u4, user_seed: 4, n_uavs: 4}
      - {scenario: paper, label: paper-u10, user_seed: 10, n_uavs: 4}
  - name: robustness
    closed_loop: true
    seeds: [0, 1, 2]
    methods:
      - {method: loiter, label: loiter-replay, controller: replay}
      - {method: sca, label: sca-mpc}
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
