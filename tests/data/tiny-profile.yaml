name: tiny
description: "End-to-end test profile: heuristics on the tiny scenario"
budget: quick
seeds: [0, 1]
experiments:
  - name: main
    methods: [hover, loiter]
    bounds: true
    scenarios:
      - tiny
      - {scenario: tiny, label: tiny-u5, user_seed: 5}
  - name: reward-ablation
    methods: [loiter]
    seeds: [0]
    scenarios:
      - {scenario: tiny, label: zeta_saf-10, overrides: {system: {zeta_saf: 10}}}
      - {scenario: tiny, label: zeta_c-0, overrides: {system: {zeta_c: 0}}}
