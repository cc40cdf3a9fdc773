# Physical-limit bound written by `tdectl bound` (tdectl_ros.bound).
# RMSE in rad of the verified trajectory; windows on the control samples.
kind: tdectl_bound_summary
version: 1
config: anticipating.yaml, case dist_sec6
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
    - 0.10262918067667443
    - 0.03173103583841404
  from_2s:
    label: t >= 2 s
    start: 2.0
    end: 10.0
    samples: 8000
    rmse:
    - 0.11104060855554962
    - 0.034672589874098755
  from_4s:
    label: 4 <= t < T
    start: 4.0
    end: 10.0
    samples: 6000
    rmse:
    - 0.12759850123449562
    - 0.03994031174638547
optimiser:
  objective: 115.39607361743924
  rmse_whole:
  - 0.1026291806941535
  - 0.03173103578187639
  verification_gap: 9.497558539628415e-08
solver:
  name: ipopt
  status: Solve_Succeeded
  converged: true
  iterations: 21
  solve_time: 1.0778945589991054
  build_time: 0.0
on_limit_fraction:
- 0.472
- 0.002
on_limit_tol: 0.001
