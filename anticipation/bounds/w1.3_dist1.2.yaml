# Physical-limit bound written by `tdectl bound` (tdectl_ros.bound).
# RMSE in rad of the verified trajectory; windows on the control samples.
kind: tdectl_bound_summary
version: 1
config: anticipating.yaml, case w1.3_dist1.2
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
    - 0.10195533167559284
    - 0.02457524357424926
  from_2s:
    label: t >= 2 s
    start: 2.0
    end: 10.0
    samples: 8000
    rmse:
    - 0.11326828553653125
    - 0.02718246266809105
  from_4s:
    label: 4 <= t < T
    start: 4.0
    end: 10.0
    samples: 6000
    rmse:
    - 0.10227798732547527
    - 0.024793208843064313
optimiser:
  objective: 109.98832253812361
  rmse_whole:
  - 0.10195533176803147
  - 0.02457524319071932
  verification_gap: 2.534860428227148e-07
solver:
  name: ipopt
  status: Solve_Succeeded
  converged: true
  iterations: 27
  solve_time: 1.1948342949981452
  build_time: 0.0
on_limit_fraction:
- 0.768
- 0.054
on_limit_tol: 0.001
