# City scale, one seed: every method on city-20k at the bisection search's M = 129
# (fixed, so that each job clusters once instead of searching M). The whole-horizon NLP and SCA refuse up
# front by their memory estimate; their decompositions (blocks of 8 and 2 UAVs, from
# hover) run;
# GPSO runs at 4 particles x 2 iterations; MATD3 with a shared actor and the mean-field
# critic trains for 10 and for 30 episodes, and matd3-strong (its residual around the
# rate-repaired loiter, shield, shared actor) with the mean-field critic for 30 episodes
# on city-20k's own layout (README, "City scale").
name: city
description: "Every method on city-20k (K = 20 000, M = 129), one seed, small budgets"
budget: quick
seeds: [0]
experiments:
  - name: scaling
    methods:
      - hover
      - loiter
      - {method: gpso, budget: {n_particles: 4, iterations: 2, threads: 1}}
      - nlp
      - sca
      - {method: sca, label: sca-blocks, config: {block_uavs: 8, warm_start: hover, max_iters: 12}}
      - {method: nlp, label: nlp-blocks,
         config: {block_uavs: 2, warm_start: hover, block_iters: 3, max_iter: 300}}
      - {method: matd3, label: matd3-shared-mf,
         config: {share_actor: true, critic: mean_field, episodes: 10}}
      - {method: matd3, label: matd3-shared-mf-quick,
         config: {share_actor: true, critic: mean_field}}
      - {method: matd3-strong, label: matd3-strong,
         config: {critic: mean_field, train_layouts: []}}
    scenarios:
      - {scenario: city-20k, label: city-20k, n_uavs: 129}
