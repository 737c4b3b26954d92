# The tiny gym-rem 3D experiment behind docs/img/render/rem3d.gif (docs/render.md):
# examples/quick-rem3d.yaml with one strategy, one seed and a few designs.
name: render-rem3d
problem: rem3d
total_steps: 80000
seeds: 1
strategies:
  - {name: single_phase, budget_per_design: 1.0}
problem_params: {quantity: 16, length: 480}
search_params: {population: 6, select_initial: false}
