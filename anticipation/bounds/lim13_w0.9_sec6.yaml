# Physical-limit bound written by `tdectl bound` (tdectl_ros.bound).
# RMSE in rad of the verified trajectory; windows on the control samples.
kind: tdectl_bound_summary
version: 1
config: anticipating.yaml, case lim13_w0.9_sec6
joints:
- joint1
- joint2
control_period: 0.001
grid: 0.01
duration: 10.0
samples: 10000
limits:
  effort_min:
  - -14.0
  - -14.0
  effort_max:
  - 13.0
  - 13.0
windows:
  whole:
    label: 0 <= t < T
    start: 0.0
    end: 10.0
    samples: 10000
    rmse:
    - 0.2297593629971507
    - 0.059818165894622924
  from_2s:
    label: t >= 2 s
    start: 2.0
    end: 10.0
    samples: 8000
    rmse:
    - 0.21406864296994413
    - 0.055602588993956086
  from_4s:
    label: 4 <= t < T
    start: 4.0
    end: 10.0
    samples: 6000
    rmse:
    - 0.24333528272924862
    - 0.0637126927034694
optimiser:
  objective: 563.6757784206227
  rmse_whole:
  - 0.2297593603683178
  - 0.059818175876599565
  verification_gap: 2.1011184169472674e-05
solver:
  name: ipopt
  status: Solve_Succeeded
  converged: true
  iterations: 23
  solve_time: 1.0538476150031784
  build_time: 0.0
on_limit_fraction:
- 0.605
- 0.003
on_limit_tol: 0.001
