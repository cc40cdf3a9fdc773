# Physical-limit bound written by `tdectl bound` (tdectl_ros.bound).
# RMSE in rad of the verified trajectory; windows on the control samples.
kind: tdectl_bound_summary
version: 1
config: anticipating.yaml, case w0.5a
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
    - 0.030774781821612137
    - 0.0077225198013839
  from_2s:
    label: t >= 2 s
    start: 2.0
    end: 10.0
    samples: 8000
    rmse:
    - 0.02887397522828382
    - 0.007188624479258596
  from_4s:
    label: 4 <= t < T
    start: 4.0
    end: 10.0
    samples: 6000
    rmse:
    - 0.029446091469096877
    - 0.007330237457233155
optimiser:
  objective: 10.067244567590528
  rmse_whole:
  - 0.030774862541039505
  - 0.007722194787699666
  verification_gap: 3.552801820724816e-05
solver:
  name: ipopt
  status: Solve_Succeeded
  converged: true
  iterations: 22
  solve_time: 1.0004216999986966
  build_time: 0.0
on_limit_fraction:
- 0.422
- 0.004
on_limit_tol: 0.001
