# The default of `python -m uavbench run-all`: every installed method on the paper
# scenario, on paper-accel (the same with an acceleration limit) and on one unseen user
# layout (user seed 4, the training fleet M = 4), 5 seeds, quick budgets, with the
# certified EE bounds of the three problems (paper and paper-accel share one). Learners
# train on the main scenarios and are rolled out on the unseen layout without
# retraining. Ends in under 10 minutes on 2 cores.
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
