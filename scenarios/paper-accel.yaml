# The paper setting with a flyable acceleration limit (SPEC 10): identical to paper.yaml
# (same users, threats, fleet and episode) except system.a_max_mps2. A slot whose velocity
# change exceeds a_max * slot_s counts as a dynamics violation, so a plan may no longer
# jitter in place at the minimum-power speed (about 38 m/s^2 for +-1.7 m every 0.3 s).
# a_max = 5 m/s^2 is PX4's default horizontal acceleration limit for multicopter position
# control, MPC_ACC_HOR_MAX = 5 m/s^2 (PX4 Autopilot, src/modules/mc_pos_control,
# multicopter position control parameters), a common limit of a flying multirotor.
# Changelog: v1 - first version.
name: paper-accel
version: 1
description: "Paper setting with a multirotor acceleration limit a_max = 5 m/s^2 (PX4 default)"
seed: 1
area_m: {x: [0, 4000], y: [0, 4000]}
altitude_m: 300
threats:
  - {center: [550, 1200], radius_m: 500}
  - {center: [2250, 2500], radius_m: 950}
users:
  hotspots:
    - {center: [3224, 3081], std_m: 300, count: 63}
    - {center: [3239, 603], std_m: 300, count: 193}
    - {center: [909, 1145], std_m: 300, count: 50}
    - {center: [739, 3209], std_m: 300, count: 80}
  trapped: {count: 8}
  uniform: {count: 6}
uavs: {count: auto, max: 20, launch: [0, 0]}
episode: {slots: 100, slot_s: 0.3}
system: {a_max_mps2: 5.0}
