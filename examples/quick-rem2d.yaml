# A few minutes on 2 cores: all four strategies of the study on gym-rem 2D,
# with small designs budgets so the comparison is visible quickly.
name: quick-rem2d
problem: rem2d
total_steps: 300000
seeds: 3
knob: quantity
strategies:
  - {name: single_phase, budget_per_design: 1.0}
  - {name: single_phase, budget_per_design: 0.25}
  - {name: retrain_end, budget_per_design: 0.25}
  - {name: retrain_every_new_best, budget_per_design: 0.25}
problem_params: {quantity: 16, length: 200}
search_params: {population: 20}
