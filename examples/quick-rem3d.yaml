# A few minutes on 2 cores: all four strategies of the study on gym-rem 3D
# (pybullet), with short episodes (2 s instead of 20 s) and few of them, so
# the comparison is visible quickly. Defaults from the registry: CMA-ES
# controllers (set `learner: de` for the study code's TwoPointsDE) and the
# tournament GA (tournament 2, crossover 0.05, the random generation varied
# before any selection, as the study's loop), here with a population of 20.
name: quick-rem3d
problem: rem3d
total_steps: 240000
seeds: 2
knob: quantity
strategies:
  - {name: single_phase, budget_per_design: 1.0}
  - {name: single_phase, budget_per_design: 0.25}
  - {name: retrain_end, budget_per_design: 0.25}
  - {name: retrain_every_new_best, budget_per_design: 0.25}
problem_params: {quantity: 16, length: 480}
search_params: {population: 20, select_initial: false}
