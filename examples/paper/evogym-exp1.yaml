# The study's Experiment 1 on evogym: 8e6 steps per run, 60 seeds, the problem's
# default quantity and length (see README "Problems"), the budget per design
# reduced on the quantity knob. Meant for a Ray cluster: see README "Scaling out".
name: paper-evogym-exp1
problem: evogym
total_steps: 8000000
seeds: 60
knob: quantity
strategies:
  - {name: single_phase, budget_per_design: 1.0}
  - {name: single_phase, budget_per_design: 0.25}
  - {name: retrain_end, budget_per_design: 0.25}
  - {name: retrain_every_new_best, budget_per_design: 0.25}   # the study drew Exp. 1 from these (coopt report --as-study)
