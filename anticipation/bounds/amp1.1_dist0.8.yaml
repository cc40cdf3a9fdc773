# Physical-limit bound written by `tdectl bound` (tdectl_ros.bound).
# RMSE in rad of the verified trajectory; windows on the control samples.
kind: tdectl_bound_summary
version: 1
config: anticipating.yaml, case amp1.1_dist0.8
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
    - 0.015440034320783322
    - 0.006844647485359472
  from_2s:
    label: t >= 2 s
    start: 2.0
    end: 10.0
    samples: 8000
    rmse:
    - 0.014635236340978427
    - 0.00370170313608179
  from_4s:
    label: 4 <= t < T
    start: 4.0
    end: 10.0
    samples: 6000
    rmse:
    - 0.014619921535370907
    - 0.003696972488469596
optimiser:
  objective: 2.852438590257337
  rmse_whole:
  - 0.015440034166641662
  - 0.006844647833064308
  verification_gap: 3.0888331448153394e-08
solver:
  name: ipopt
  status: Solve_Succeeded
  converged: true
  iterations: 23
  solve_time: 1.0097524840020924
  build_time: 0.0
on_limit_fraction:
- 0.381
- 0.004
on_limit_tol: 0.001
