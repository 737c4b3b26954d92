# The study's Experiment 1 on RoboGrammar (flat terrain) at the study's per-design budget
# (64 MPPI samples x 128 control steps = 8,192 study steps), with results above the bound
# kept as the study kept them, and retrain_seed: search. Reduced from 8e6 to 2e5 steps per
# run (24 full-budget designs) and from 60 to 3 seeds. NOT run on the 2-core machine the
# README's numbers come from: about 4.5 core-hours (MPPI ~50k physics steps/s per core,
# ~272 physics steps per study step); bash examples/reproduce/run.sh robogrammar on a cluster.
name: reproduce-robogrammar
problem: robogrammar
total_steps: 200000
seeds: 3
retrain_seed: search
strategies:
  - {name: single_phase, budget_per_design: 1.0}
  - {name: single_phase, budget_per_design: 0.25}
  - {name: retrain_end, budget_per_design: 0.25}
  - {name: retrain_every_new_best, budget_per_design: 0.25}
problem_params: {above_bound: keep}
