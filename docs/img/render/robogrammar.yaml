# The tiny RoboGrammar experiment behind docs/img/render/robogrammar.gif (docs/render.md):
# examples/quick-robogrammar.yaml with one strategy, one seed and a few designs.
name: render-robogrammar
problem: robogrammar
total_steps: 4096
seeds: 1
strategies:
  - {name: single_phase, budget_per_design: 1.0}
problem_params: {quantity: 16, length: 32}
learner_params: {first_samples: 64}
