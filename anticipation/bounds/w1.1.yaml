# Physical-limit bound written by `tdectl bound` (tdectl_ros.bound).
# RMSE in rad of the verified trajectory; windows on the control samples.
kind: tdectl_bound_summary
version: 1
config: anticipating.yaml, case w1.1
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
    - 0.036708408202895434
    - 0.009195897002095891
  from_2s:
    label: t >= 2 s
    start: 2.0
    end: 10.0
    samples: 8000
    rmse:
    - 0.0402904556836006
    - 0.00991975566183073
  from_4s:
    label: 4 <= t < T
    start: 4.0
    end: 10.0
    samples: 6000
    rmse:
    - 0.04482216120652083
    - 0.01103834053623058
optimiser:
  objective: 14.320717543029259
  rmse_whole:
  - 0.03670841617671014
  - 0.009195865163233551
  verification_gap: 2.438127058440598e-06
solver:
  name: ipopt
  status: Solve_Succeeded
  converged: true
  iterations: 24
  solve_time: 1.0680754670029273
  build_time: 0.0
on_limit_fraction:
- 0.602
- 0.003
on_limit_tol: 0.001
