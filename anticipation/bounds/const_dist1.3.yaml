# Physical-limit bound written by `tdectl bound` (tdectl_ros.bound).
# RMSE in rad of the verified trajectory; windows on the control samples.
kind: tdectl_bound_summary
version: 1
config: anticipating.yaml, case const_dist1.3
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
    - 42.75756972956497
    - 0.963008620723467
  from_2s:
    label: t >= 2 s
    start: 2.0
    end: 10.0
    samples: 8000
    rmse:
    - 47.80441408150539
    - 1.0766648509519483
  from_4s:
    label: 4 <= t < T
    start: 4.0
    end: 10.0
    samples: 6000
    rmse:
    - 55.19977975649119
    - 1.2432108778454778
optimiser:
  objective: 9.940565325488071
  rmse_whole:
  - 0.029834664141606536
  - 0.010195555311327827
  verification_gap: 146.62213682774623
solver:
  name: ipopt
  status: Solve_Succeeded
  converged: true
  iterations: 19
  solve_time: 1.1175902469985886
  build_time: 0.0
on_limit_fraction:
- 0.549
- 0.143
on_limit_tol: 0.001
