# Physical-limit bound written by `tdectl bound` (tdectl_ros.bound).
# RMSE in rad of the verified trajectory; windows on the control samples.
kind: tdectl_bound_summary
version: 1
config: anticipating.yaml, case len1.1
joints:
- joint1
- joint2
control_period: 0.001
grid: 0.01
duration: 10.0
samples: 10000
limits:
  effort_min:
  - -16.0
  - -16.0
  effort_max:
  - 15.0
  - 15.0
windows:
  whole:
    label: 0 <= t < T
    start: 0.0
    end: 10.0
    samples: 10000
    rmse:
    - 0.03157918498427201
    - 0.00816882488925018
  from_2s:
    label: t >= 2 s
    start: 2.0
    end: 10.0
    samples: 8000
    rmse:
    - 0.031092512487432035
    - 0.007837561052500585
  from_4s:
    label: 4 <= t < T
    start: 4.0
    end: 10.0
    samples: 6000
    rmse:
    - 0.030869752854454854
    - 0.0077745484427411676
optimiser:
  objective: 10.639745962877498
  rmse_whole:
  - 0.03157913878326268
  - 0.008169001774708225
  verification_gap: 2.9183230937923632e-05
solver:
  name: ipopt
  status: Solve_Succeeded
  converged: true
  iterations: 24
  solve_time: 1.0747984890003863
  build_time: 0.0
on_limit_fraction:
- 0.663
- 0.003
on_limit_tol: 0.001
