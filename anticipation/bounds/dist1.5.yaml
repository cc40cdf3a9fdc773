# Physical-limit bound written by `tdectl bound` (tdectl_ros.bound).
# RMSE in rad of the verified trajectory; windows on the control samples.
kind: tdectl_bound_summary
version: 1
config: anticipating.yaml, case dist1.5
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
    - 0.06252657440829677
    - 0.1219927407404623
  from_2s:
    label: t >= 2 s
    start: 2.0
    end: 10.0
    samples: 8000
    rmse:
    - 0.06222382005384503
    - 0.1221575675316849
  from_4s:
    label: 4 <= t < T
    start: 4.0
    end: 10.0
    samples: 6000
    rmse:
    - 0.061434578199769094
    - 0.12212977802786358
optimiser:
  objective: 187.91801230812047
  rmse_whole:
  - 0.06252662450143084
  - 0.12199271477948627
  verification_gap: 4.700421769454621e-05
solver:
  name: ipopt
  status: Solve_Succeeded
  converged: true
  iterations: 23
  solve_time: 1.0198928270001488
  build_time: 0.0
on_limit_fraction:
- 0.811
- 0.31
on_limit_tol: 0.001
