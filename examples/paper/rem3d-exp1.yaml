# The study's Experiment 1 on rem3d: 8e6 steps per run, 60 seeds, the problem's
# default quantity and length (see README "Problems"), the budget per design
# reduced on the quantity knob. Meant for a Ray cluster: see README "Scaling out".
name: paper-rem3d-exp1
problem: rem3d
total_steps: 8000000
seeds: 60
knob: quantity
strategies:
  - {name: single_phase, budget_per_design: 1.0}
  - {name: single_phase, budget_per_design: 0.25}
  - {name: retrain_end, budget_per_design: 0.25}
  - {name: retrain_every_new_best, budget_per_design: 0.25}   # the study drew Exp. 1 from these (coopt report --as-study)
# The study varies its random generation before selecting (modular_er/ea/single.py:101-119).
search_params: {select_initial: false}
# The study code trains the controllers with nevergrad TwoPointsDE (modular_er/eval.py:287-289;
# its text says CMA-ES).
learner: de
# The study mutates once, so a child can equal its parent (coopt redraws by default).
problem_params: {force_change: false}
