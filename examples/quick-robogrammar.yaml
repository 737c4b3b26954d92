# A few minutes on 2 cores: the study's four strategies on RoboGrammar (MCTS over
# the graph grammar, MPPI control in MuJoCo), with small per-design budgets
# (16 samples x 32 control steps, a 64-sample first update) so a run is quick.
name: quick-robogrammar
problem: robogrammar
total_steps: 4096
seeds: 2
knob: quantity
strategies:
  - {name: single_phase, budget_per_design: 1.0}
  - {name: single_phase, budget_per_design: 0.25}
  - {name: retrain_end, budget_per_design: 0.25}
  - {name: retrain_every_new_best, budget_per_design: 0.25}
problem_params: {quantity: 16, length: 32}
learner_params: {first_samples: 64}
