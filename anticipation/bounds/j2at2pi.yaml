# Physical-limit bound written by `tdectl bound` (tdectl_ros.bound).
# RMSE in rad of the verified trajectory; windows on the control samples.
kind: tdectl_bound_summary
version: 1
config: anticipating.yaml, case j2at2pi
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
    - 0.04438599600321906
    - 0.014674249055715287
  from_2s:
    label: t >= 2 s
    start: 2.0
    end: 10.0
    samples: 8000
    rmse:
    - 0.04372584720362815
    - 0.010916610158784302
  from_4s:
    label: 4 <= t < T
    start: 4.0
    end: 10.0
    samples: 6000
    rmse:
    - 0.04338565770691477
    - 0.010841603465038905
optimiser:
  objective: 21.85450226485464
  rmse_whole:
  - 0.044385997136539415
  - 0.014674245625604685
  verification_gap: 1.5309147158582004e-06
solver:
  name: ipopt
  status: Solve_Succeeded
  converged: true
  iterations: 22
  solve_time: 1.0576654030010104
  build_time: 0.0
on_limit_fraction:
- 0.711
- 0.004
on_limit_tol: 0.001
