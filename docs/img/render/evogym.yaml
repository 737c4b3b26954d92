# The tiny Evogym experiment behind docs/img/render/evogym.gif (docs/render.md):
# examples/quick-evogym.yaml with one strategy, one seed and a few designs.
name: render-evogym
problem: evogym
total_steps: 20000
seeds: 1
strategies:
  - {name: single_phase, budget_per_design: 1.0}
problem_params: {quantity: 20, length: 128}
search_params: {population: 4}
