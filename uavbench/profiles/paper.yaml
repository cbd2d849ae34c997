# The paper's experiments at the paper's budgets (hours on 2 cores; see README).
name: paper
description: "The paper's experiments at the paper's budgets"
budget: paper
seeds: [0, 1, 2, 3, 4]
experiments:
  - name: main                       # six-way learner comparison + every baseline
    scenarios: [paper, paper-accel]
    bounds: true
    methods:
      - hover
      - loiter
      - gpso
      - opso
      - nlp
      - sca
      - {method: matd3, label: matd3-takm, config: {init: takm}}
      - {method: matd3, label: matd3-preplace, config: {init: preplace}}
      - {method: matd3, label: matd3-random, config: {init: random}}
      - {method: matd3, label: matd3-ckm, config: {init: ckm}}
      - {method: maddpg, label: maddpg-takm, config: {init: takm}}
      - {method: maddpg, label: maddpg-preplace, config: {init: preplace}}
      - {method: maddpg, label: maddpg-random, config: {init: random}}
      - {method: maddpg, label: maddpg-ckm, config: {init: ckm}}
  - name: unseen-users               # trained on paper (user seed 1), no retraining
    bounds: true
    methods:
      - hover
      - loiter
      - {method: matd3, label: matd3-takm, config: {init: takm, train_scenario: paper}}
      - {method: maddpg, label: maddpg-takm, config: {init: takm, train_scenario: paper}}
    scenarios:
      - {scenario: paper, label: paper-u4, user_seed: 4, n_uavs: 4}
      - {scenario: paper, label: paper-u10, user_seed: 10, n_uavs: 4}
      - {scenario: paper, label: paper-u11, user_seed: 11, n_uavs: 4}
      - {scenario: paper, label: paper-u14, user_seed: 14, n_uavs: 4}
      - {scenario: paper, label: paper-u17, user_seed: 17, n_uavs: 4}
      - {scenario: paper, label: paper-u22, user_seed: 22, n_uavs: 4}
      - {scenario: paper, label: paper-u27, user_seed: 27, n_uavs: 4}
      - {scenario: paper, label: paper-u30, user_seed: 30, n_uavs: 4}
  - name: threats-2                  # the second threat set, policy trained on paper
    bounds: true
    methods:
      - hover
      - loiter
      - gpso
      - opso
      - nlp
      - sca
      - {method: matd3, label: matd3-takm, config: {init: takm, train_scenario: paper}}
    scenarios: [threats-2]
  - name: user-sweep                 # K = 200, 400, 600 with M = 4 and Algorithm 2's M; 1500
    methods: [hover, loiter, opso, {method: matd3, label: matd3-takm, config: {init: takm}}]
    scenarios:
      - {scenario: users-200, label: users-200-m4, n_uavs: 4}
      - {scenario: users-200, label: users-200-alg2}
      - {scenario: paper, label: users-400-m4, n_uavs: 4}
      - {scenario: users-600, label: users-600-m4, n_uavs: 4}
      - {scenario: users-600, label: users-600-alg2}
      - {scenario: users-1500, label: users-1500-alg2}
  - name: altitude-sweep             # H = 100, 200, 250, 300 m
    methods: [hover, loiter, opso, {method: matd3, label: matd3-takm, config: {init: takm}}]
    scenarios:
      - {scenario: altitude-100, label: altitude-100}
      - {scenario: altitude-200, label: altitude-200}
      - {scenario: altitude-250, label: altitude-250}
      - {scenario: paper, label: altitude-300}
  - name: reward-ablation            # zeta_e = 0, zeta_c = 0, zeta_saf in {3, 5, 10, 15}
    methods: [opso, {method: matd3, label: matd3-takm, config: {init: takm}}]
    scenarios:
      - {scenario: paper, label: zeta_e-0, overrides: {system: {zeta_e: 0}}}
      - {scenario: paper, label: zeta_c-0, overrides: {system: {zeta_c: 0}}}
      - {scenario: paper, label: zeta_saf-3, overrides: {system: {zeta_saf: 3}}}
      - {scenario: paper, label: zeta_saf-5, overrides: {system: {zeta_saf: 5}}}
      - {scenario: paper, label: zeta_saf-10, overrides: {system: {zeta_saf: 10}}}
      - {scenario: paper, label: zeta_saf-15, overrides: {system: {zeta_saf: 15}}}
