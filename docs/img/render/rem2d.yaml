# The tiny gym-rem 2D experiment behind docs/img/render/rem2d.gif (docs/render.md):
# examples/quick-rem2d.yaml with one strategy, one seed and a few designs.
name: render-rem2d
problem: rem2d
total_steps: 60000
seeds: 1
strategies:
  - {name: single_phase, budget_per_design: 1.0}
problem_params: {quantity: 16, length: 200}
search_params: {population: 6}
