# Physical-limit bound written by `tdectl bound` (tdectl_ros.bound).
# RMSE in rad of the verified trajectory; windows on the control samples.
kind: tdectl_bound_summary
version: 1
config: anticipating.yaml, case amp0.8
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
    - 0.030160588830264165
    - 0.0077896600212900985
  from_2s:
    label: t >= 2 s
    start: 2.0
    end: 10.0
    samples: 8000
    rmse:
    - 0.026609887911832122
    - 0.006829942644112813
  from_4s:
    label: 4 <= t < T
    start: 4.0
    end: 10.0
    samples: 6000
    rmse:
    - 0.026421371369793476
    - 0.0067780755525928575
optimiser:
  objective: 9.703399202118364
  rmse_whole:
  - 0.03016059165311057
  - 0.007789648987351938
  verification_gap: 8.188879392800885e-06
solver:
  name: ipopt
  status: Solve_Succeeded
  converged: true
  iterations: 24
  solve_time: 1.1121016959987173
  build_time: 0.0
on_limit_fraction:
- 0.601
- 0.0
on_limit_tol: 0.001
