# City scale, one seed: every method on city-20k at Algorithm 2's M = 129 (fixed, so that
# each job clusters once instead of searching M). The NLP and the SCA refuse up front by
# their memory estimate; GPSO runs at 4 particles x 2 iterations; MATD3 with a shared
# actor and the mean-field critic trains for 10 and for 30 episodes. About 17 min of
# jobs on 2 cores (README, "City scale").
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
      - {method: matd3, label: matd3-shared-mf,
         config: {share_actor: true, critic: mean_field, episodes: 10}}
      - {method: matd3, label: matd3-shared-mf-quick,
         config: {share_actor: true, critic: mean_field}}
    scenarios:
      - {scenario: city-20k, label: city-20k, n_uavs: 129}
