# A few minutes on 2 idle cores: all four strategies of the study on Evogym
# Walker-v0 (5x5 soft robots), with 20 PPO updates per design instead of 1000
# and a GA population of 10 instead of 25. As in the study a quantity of 20
# trains 21 rollouts of 128 steps; a training this short has no evaluation due
# (the study's come after updates 0, 50, 100, ... once two training episodes
# ended), so each design ends with one 500-step deterministic evaluation,
# which the ledger charges. The quarter-budget search trains 5 updates, its
# retrain 20 from the same seed: the retrain continues the search's training,
# and with the study's initial policy (action means spread over evogym's
# [0.6, 1.6], not all clipped to 0.6) their fitnesses differ.
# Defaults from the registry: the ppo learner (the study's settings) and evogym's GA.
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
