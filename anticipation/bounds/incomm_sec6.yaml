# Physical-limit bound written by `tdectl bound` (tdectl_ros.bound).
# RMSE in rad of the verified trajectory; windows on the control samples.
kind: tdectl_bound_summary
version: 1
config: anticipating.yaml, case incomm_sec6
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
    - 0.2089212920070033
    - 0.041489421887997556
  from_2s:
    label: t >= 2 s
    start: 2.0
    end: 10.0
    samples: 8000
    rmse:
    - 0.18738537147234974
    - 0.039211822013007755
  from_4s:
    label: 4 <= t < T
    start: 4.0
    end: 10.0
    samples: 6000
    rmse:
    - 0.20699277773672797
    - 0.043984794013421424
optimiser:
  objective: 453.6947838241552
  rmse_whole:
  - 0.2089212922022523
  - 0.04148942090408817
  verification_gap: 1.3950870074164179e-06
solver:
  name: ipopt
  status: Solve_Succeeded
  converged: true
  iterations: 27
  solve_time: 1.2026484460002393
  build_time: 0.0
on_limit_fraction:
- 0.647
- 0.003
on_limit_tol: 0.001
