# Physical-limit bound written by `tdectl bound` (tdectl_ros.bound).
# RMSE in rad of the verified trajectory; windows on the control samples.
kind: tdectl_bound_summary
version: 1
config: anticipating.yaml, case incommensurate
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
    - 0.036226198187715906
    - 0.008555162882078641
  from_2s:
    label: t >= 2 s
    start: 2.0
    end: 10.0
    samples: 8000
    rmse:
    - 0.039105574793812714
    - 0.008896358373643666
  from_4s:
    label: 4 <= t < T
    start: 4.0
    end: 10.0
    samples: 6000
    rmse:
    - 0.03416924395455276
    - 0.008210762848677621
optimiser:
  objective: 13.855282470570499
  rmse_whole:
  - 0.03622619831949092
  - 0.008555162323063345
  verification_gap: 9.410454624436682e-07
solver:
  name: ipopt
  status: Solve_Succeeded
  converged: true
  iterations: 24
  solve_time: 1.0965208750021702
  build_time: 0.0
on_limit_fraction:
- 0.613
- 0.003
on_limit_tol: 0.001
