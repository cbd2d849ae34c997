# The paper's experiments at the paper's budgets (days on 2 cores; see README).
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
  - name: strong                     # matd3-strong beside the paper's MATD3, loiter and the NLP
    bounds: true                     # (trained on paper; unseen layouts without retraining)
    methods:
      - loiter
      - {method: nlp, seeds: [0]}    # its plan does not depend on the seed (n_starts 1)
      - {method: matd3, label: matd3-takm, config: {init: takm, train_scenario: paper}}
      - {method: matd3-strong, config: {train_scenario: paper}}
    scenarios:
      - paper
      - {scenario: paper, label: paper-u4, user_seed: 4, n_uavs: 4}
      - {scenario: paper, label: paper-u10, user_seed: 10, n_uavs: 4}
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
  - name: robustness                 # closed-loop track: every disturbance over levels
    closed_loop: true
    methods:
      - {method: hover, controller: replay}
      - {method: loiter, label: loiter-replay, controller: replay}
      - {method: loiter, label: loiter-track, controller: track}
      - gpso
      - opso
      - {method: nlp, label: nlp-replay, controller: replay}
      - {method: nlp, label: nlp-track, controller: track}
      - {method: nlp, label: nlp-mpc, controller: replan}
      - {method: sca, label: sca-mpc, controller: replan}
      - {method: matd3, label: matd3-takm, config: {init: takm}}
      - {method: maddpg, label: maddpg-takm, config: {init: takm}}
      - matd3-strong
      - {method: matd3, label: matd3-dr, config: {init: takm, train_disturbances: {wind: {gust_sigma_mps: 3}, gps: {sigma_m: 10}, mobility: {speed_mps: 1.5}}}}
    scenarios:
      - {scenario: paper, label: calm, disturbance: none, level: 0}
      - {scenario: paper, label: wind-3, disturbance: wind, level: 3,
         overrides: {disturbances: {wind: {mean_mps: [3, 0], gust_sigma_mps: 1}}}}
      - {scenario: paper, label: wind-6, disturbance: wind, level: 6,
         overrides: {disturbances: {wind: {mean_mps: [6, 0], gust_sigma_mps: 1}}}}
      - {scenario: paper, label: wind-9, disturbance: wind, level: 9,
         overrides: {disturbances: {wind: {mean_mps: [9, 0], gust_sigma_mps: 1}}}}
      - {scenario: paper, label: gps-5, disturbance: gps, level: 5,
         overrides: {disturbances: {gps: {sigma_m: 5}}}}
      - {scenario: paper, label: gps-20, disturbance: gps, level: 20,
         overrides: {disturbances: {gps: {sigma_m: 20}}}}
      - {scenario: paper, label: gps-50, disturbance: gps, level: 50,
         overrides: {disturbances: {gps: {sigma_m: 50}}}}
      - {scenario: paper, label: users-1.5, disturbance: mobility, level: 1.5,
         overrides: {disturbances: {mobility: {speed_mps: 1.5}}}}
      - {scenario: paper, label: users-5, disturbance: mobility, level: 5,
         overrides: {disturbances: {mobility: {speed_mps: 5}}}}
      - {scenario: paper, label: onoff-20, disturbance: activity, level: 20,
         overrides: {disturbances: {activity: {off_fraction: 0.2}}}}
      - {scenario: paper, label: popup, disturbance: popup, level: 1,
         overrides: {disturbances: {popup_threat: {center: [3240, 600], radius_m: 25, slot: 20}}}}
      - {scenario: paper, label: jetson, disturbance: compute, level: 1.28e12,
         overrides: {disturbances: {compute: {preset: jetson-orin-nano}}}}
      - {scenario: paper, label: stm32h7, disturbance: compute, level: 9.6e8,
         overrides: {disturbances: {compute: {preset: stm32h7}}}}
  - name: scaling                    # city-20k at the bisection's M = 129: what runs, what refuses
    seeds: [0, 1, 2]
    methods:
      - hover
      - loiter
      - {method: gpso, budget: {n_particles: 10, iterations: 10, threads: 2}}
      - {method: opso, budget: {n_particles: 10, iterations: 10, threads: 2}}
      - nlp                          # refuses: T x M x K links exceed its memory estimate
      - sca                          # likewise
      - {method: sca, label: sca-blocks, budget: paper,   # the decomposition runs
         config: {block_uavs: 8, warm_start: hover}}
      - {method: nlp, label: nlp-blocks,
         config: {block_uavs: 2, warm_start: hover, block_iters: 10}}
      - {method: matd3, label: matd3-takm, config: {init: takm}}  # refuses: max_link_evals
      - {method: matd3, label: matd3-shared-mf, budget: quick,
         config: {share_actor: true, critic: mean_field}}
      - {method: matd3-strong, budget: quick,        # residual around the repaired loiter
         config: {critic: mean_field, train_layouts: []}}
    scenarios:                       # M fixed at Algorithm 2's 129 (the same clustering,
      - {scenario: city-20k, label: city-20k, n_uavs: 129}  # without 14 searches per job)
  - name: tune                       # equal tuning budgets: default vs. tuned, held out
    tune: {trials: 16, time_budget_s: 14400, layouts: [2, 3], seeds: [100], budget: paper}
    methods:
      - {method: gpso, label: gpso-default}
      - {method: gpso, label: gpso-tuned, budget: tuned}
      - {method: opso, label: opso-default}
      - {method: opso, label: opso-tuned, budget: tuned}
      - {method: nlp, label: nlp-default}
      - {method: nlp, label: nlp-tuned, budget: tuned}
      - {method: sca, label: sca-default}
      - {method: sca, label: sca-tuned, budget: tuned}
      - {method: matd3, label: matd3-default}
      - {method: matd3, label: matd3-tuned, budget: tuned}
      - {method: maddpg, label: maddpg-default}
      - {method: maddpg, label: maddpg-tuned, budget: tuned}
      - {method: matd3-strong, label: matd3-strong-default}
      - {method: matd3-strong, label: matd3-strong-tuned, budget: tuned}
    scenarios:                       # scored on layouts the tuning never saw (2, 3 held out)
      - paper
      - {scenario: paper, label: paper-u4, user_seed: 4, n_uavs: 4}
