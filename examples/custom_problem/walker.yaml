# The template problem under two of the study's strategies: 4 runs, 306 trainings, 15 CPU seconds:
#   cd examples/custom_problem && coopt run walker.yaml
# (or, with the folder installed, `problem: planar_walker`).
name: planar-walker
problem: planar_walker:PlanarWalker
total_steps: 150000
seeds: 2
strategies:
  - {name: single_phase, budget_per_design: 1.0}
  - {name: retrain_end, budget_per_design: 0.25}
problem_params: {quantity: 16, length: 300}
