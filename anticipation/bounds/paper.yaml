# Physical-limit bound written by `tdectl bound` (tdectl_ros.bound).
# RMSE in rad of the verified trajectory; windows on the control samples.
kind: tdectl_bound_summary
version: 1
config: anticipating.yaml, case paper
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
    - 0.02515905658397518
    - 0.006573298959744407
  from_2s:
    label: t >= 2 s
    start: 2.0
    end: 10.0
    samples: 8000
    rmse:
    - 0.024405544880731014
    - 0.00619680845481304
  from_4s:
    label: 4 <= t < T
    start: 4.0
    end: 10.0
    samples: 6000
    rmse:
    - 0.02429347814156853
    - 0.006164648910237773
optimiser:
  objective: 6.761863872341561
  rmse_whole:
  - 0.025159061484100742
  - 0.006573280191304345
  verification_gap: 2.100677313543464e-06
solver:
  name: ipopt
  status: Solve_Succeeded
  converged: true
  iterations: 24
  solve_time: 1.1118351280001662
  build_time: 0.0
on_limit_fraction:
- 0.465
- 0.003
on_limit_tol: 0.001
