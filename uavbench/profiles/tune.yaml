# Equal tuning budgets at quick budgets: each method tuned by `python -m uavbench tune`
# (6 trials, 15 min of trials at most, on user layouts 2 and 3 with method seed 100),
# then its default and its tuned budget scored on held-out layouts (paper's own, user
# seed 1, and user seed 4) with seeds 0-2. The tuned budgets land in <store>/tuned/; a
# second run-all reuses them. The paper profile's `tune` experiment is the same at the
# paper's budgets.
name: tune
description: "Equal-budget tuning of every method at quick budgets, scored on held-out layouts"
budget: quick
seeds: [0, 1, 2]
experiments:
  - name: tune
    tune: {trials: 6, time_budget_s: 900, layouts: [2, 3], seeds: [100], budget: quick}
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
    scenarios:
      - paper
      - {scenario: paper, label: paper-u4, user_seed: 4, n_uavs: 4}
