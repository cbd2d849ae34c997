name: tiny
description: "End-to-end test profile: heuristics on the tiny scenario"
budget: quick
seeds: [0, 1]
experiments:
  - name: main
    methods: [hover, loiter]
    scenarios:
      - tiny
      - {scenario: tiny, label: tiny-u5, user_seed: 5}
