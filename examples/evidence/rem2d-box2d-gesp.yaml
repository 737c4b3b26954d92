# rem2d-box2d.yaml's setting with the study's authors' early-stop rule gesp on single_phase @ 1,
# as their code ran it (every design at the full budget; grace and cap at the study's ratios).
name: evidence-rem2d-box2d-gesp
problem: rem2d
total_steps: 1000000
seeds: 10
knob: quantity
strategies:
  - {name: single_phase, budget_per_design: 1.0, early_stop: gesp}
problem_params: {force_change: false}
