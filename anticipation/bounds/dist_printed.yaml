# Physical-limit bound written by `tdectl bound` (tdectl_ros.bound).
# RMSE in rad of the verified trajectory; windows on the control samples.
kind: tdectl_bound_summary
version: 1
config: anticipating.yaml, case dist_printed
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
    - 0.007978244754070756
    - 0.0025353894363971618
  from_2s:
    label: t >= 2 s
    start: 2.0
    end: 10.0
    samples: 8000
    rmse:
    - 0.0033763116204675214
    - 0.0008547336846143908
  from_4s:
    label: 4 <= t < T
    start: 4.0
    end: 10.0
    samples: 6000
    rmse:
    - 0.00337631179405611
    - 0.0008547329985421437
optimiser:
  objective: 0.7008058894930326
  rmse_whole:
  - 0.007978244577766596
  - 0.0025353899910351887
  verification_gap: 1.3878416116330783e-07
solver:
  name: ipopt
  status: Solve_Succeeded
  converged: true
  iterations: 21
  solve_time: 0.9228113659992232
  build_time: 0.0
on_limit_fraction:
- 0.456
- 0.003
on_limit_tol: 0.001
