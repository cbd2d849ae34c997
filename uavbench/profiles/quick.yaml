# The default of `python -m uavbench run-all`: every installed method on the paper
# scenario and on one unseen user layout (user seed 4, the training fleet M = 4),
# 2 seeds, quick budgets. Learners train on `paper` and are rolled out on the
# unseen layout without retraining. Ends in under 10 minutes on 2 cores.
name: quick
description: "Every method, paper + one unseen-user layout, 2 seeds, quick budgets"
budget: quick
seeds: [0, 1]
experiments:
  - name: main
    methods: all
    scenarios: [paper]
  - name: unseen-users
    methods: all
    scenarios:
      - {scenario: paper, label: paper-u4, user_seed: 4, n_uavs: 4}
    method_config:
      matd3: {train_scenario: paper}
      maddpg: {train_scenario: paper}
