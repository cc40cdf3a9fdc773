# Physical-limit bound written by `tdectl bound` (tdectl_ros.bound).
# RMSE in rad of the verified trajectory; windows on the control samples.
kind: tdectl_bound_summary
version: 1
config: anticipating.yaml, case step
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
    - 8.238334847611949
    - 74.28596624517363
  from_2s:
    label: t >= 2 s
    start: 2.0
    end: 10.0
    samples: 8000
    rmse:
    - 9.21072074625457
    - 83.05423439720492
  from_4s:
    label: 4 <= t < T
    start: 4.0
    end: 10.0
    samples: 6000
    rmse:
    - 10.63562365890512
    - 95.90276916908887
optimiser:
  objective: 3.892631615389575
  rmse_whole:
  - 0.016955061525580673
  - 0.010089055961918895
  verification_gap: 210.05349681962508
solver:
  name: ipopt
  status: Solve_Succeeded
  converged: true
  iterations: 22
  solve_time: 0.9813819180017163
  build_time: 0.0
on_limit_fraction:
- 0.292
- 0.009
on_limit_tol: 0.001
