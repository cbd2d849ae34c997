# Written by `python -m uavbench hard-set` with the set (docs/hard.md).
name: hard
description: The hard set (24 instances), 5 seeds, every method at its hard budget
budget: paper
seeds: [0, 1, 2, 3, 4]
experiments:
- name: hard-static
  closed_loop: false
  methods: [loiter, gpso, sca, nlp, matd3-strong]
  method_config:
    gpso: {n_particles: 100, iterations: 200, threads: 1}
    matd3-strong: {episodes: 150, train_generator_seed: 4611686018427387904}
  scenarios:
  - {scenario: hard/hard-02-static, label: hard-02-static}
  - {scenario: hard/hard-04-static, label: hard-04-static}
  - {scenario: hard/hard-05-static, label: hard-05-static}
  - {scenario: hard/hard-06-static, label: hard-06-static}
  - {scenario: hard/hard-07-static, label: hard-07-static}
  - {scenario: hard/hard-08-static, label: hard-08-static}
  - {scenario: hard/hard-09-static, label: hard-09-static}
  - {scenario: hard/hard-10-static, label: hard-10-static}
  - {scenario: hard/hard-11-static, label: hard-11-static}
  - {scenario: hard/hard-12-static, label: hard-12-static}
  - {scenario: hard/hard-18-static, label: hard-18-static}
  bounds: true
- name: hard-dynamic
  closed_loop: true
  methods:
  - {method: loiter, label: loiter-replay, controller: replay}
  - {method: gpso, label: gpso-replan, controller: replan}
  - {method: sca, label: sca-mpc, controller: replan}
  - {method: nlp, label: nlp-mpc, controller: replan}
  - {method: matd3-strong, controller: replan}
  - {method: sca, label: sca-clairvoyant, controller: clairvoyant}
  method_config:
    gpso: {n_particles: 100, iterations: 200, threads: 1}
    matd3-strong: {episodes: 150, train_generator_seed: 4611686018427387904}
  scenarios:
  - {scenario: hard/hard-01-spreading, label: hard-01-spreading}
  - {scenario: hard/hard-13-evacuation, label: hard-13-evacuation}
  - {scenario: hard/hard-14-failure, label: hard-14-failure}
  - {scenario: hard/hard-15-myopic, label: hard-15-myopic}
  - {scenario: hard/hard-16-popup, label: hard-16-popup}
  - {scenario: hard/hard-17-spreading, label: hard-17-spreading}
  - {scenario: hard/hard-20-surge, label: hard-20-surge}
  - {scenario: hard/hard-23-evacuation, label: hard-23-evacuation}
  - {scenario: hard/hard-24-myopic, label: hard-24-myopic}
  bounds: {slot_group: 30, power_points: 4, max_boxes: 100}
- name: hard-seeded
  closed_loop: true
  methods:
  - {method: loiter, label: loiter-replay, controller: replay}
  - {method: gpso, label: gpso-replan, controller: replan}
  - {method: sca, label: sca-mpc, controller: replan}
  - {method: nlp, label: nlp-mpc, controller: replan}
  - {method: matd3-strong, controller: replan}
  - {method: sca, label: sca-clairvoyant, controller: clairvoyant}
  method_config:
    gpso: {n_particles: 100, iterations: 200, threads: 1}
    matd3-strong: {episodes: 150, train_generator_seed: 4611686018427387904}
  scenarios:
  - {scenario: hard/hard-03-windy, label: hard-03-windy}
  - {scenario: hard/hard-19-storm, label: hard-19-storm}
  - {scenario: hard/hard-21-walking, label: hard-21-walking}
  - {scenario: hard/hard-22-windy, label: hard-22-windy}
  bounds: {slot_group: 30, power_points: 4, max_boxes: 100}
