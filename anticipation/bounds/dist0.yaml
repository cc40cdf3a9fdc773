# Physical-limit bound written by `tdectl bound` (tdectl_ros.bound).
# RMSE in rad of the verified trajectory; windows on the control samples.
kind: tdectl_bound_summary
version: 1
config: anticipating.yaml, case dist0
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
    - 0.00745275308256814
    - 0.0022485277533589947
  from_2s:
    label: t >= 2 s
    start: 2.0
    end: 10.0
    samples: 8000
    rmse:
    - 0.0005780791049524352
    - 0.0001440595621179689
  from_4s:
    label: 4 <= t < T
    start: 4.0
    end: 10.0
    samples: 6000
    rmse:
    - 0.0005780787939847439
    - 0.00014406149226830063
optimiser:
  objective: 0.6059940509533457
  rmse_whole:
  - 0.007452753140462162
  - 0.002248527456507072
  verification_gap: 3.364575975495221e-06
solver:
  name: ipopt
  status: Solve_Succeeded
  converged: true
  iterations: 23
  solve_time: 1.1237800529997912
  build_time: 0.0
on_limit_fraction:
- 0.389
- 0.002
on_limit_tol: 0.001
