# About 5 minutes on 2 cores: all four strategies of the study on Evogym
# Walker-v0 (5x5 soft robots), with 20 PPO updates per design instead of 1000
# (each design still ends with one 500-step deterministic evaluation, which
# the ledger charges) and a GA population of 10 instead of 25. Defaults from
# the registry: the ppo learner (the study's settings) and evogym's GA.
name: quick-evogym
problem: evogym
total_steps: 30000
seeds: 2
knob: quantity
strategies:
  - {name: single_phase, budget_per_design: 1.0}
  - {name: single_phase, budget_per_design: 0.25}
  - {name: retrain_end, budget_per_design: 0.25}
  - {name: retrain_every_new_best, budget_per_design: 0.25}
problem_params: {quantity: 20, length: 128}
search_params: {population: 10}
