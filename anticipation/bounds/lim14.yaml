# Physical-limit bound written by `tdectl bound` (tdectl_ros.bound).
# RMSE in rad of the verified trajectory; windows on the control samples.
kind: tdectl_bound_summary
version: 1
config: anticipating.yaml, case lim14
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
  - 14.0
  - 14.0
windows:
  whole:
    label: 0 <= t < T
    start: 0.0
    end: 10.0
    samples: 10000
    rmse:
    - 0.0345915329529492
    - 0.00892459464299336
  from_2s:
    label: t >= 2 s
    start: 2.0
    end: 10.0
    samples: 8000
    rmse:
    - 0.03425260423636146
    - 0.008662858576931838
  from_4s:
    label: 4 <= t < T
    start: 4.0
    end: 10.0
    samples: 6000
    rmse:
    - 0.03398221685031299
    - 0.008586838314572794
optimiser:
  objective: 12.762225359719015
  rmse_whole:
  - 0.034591506978771024
  - 0.008924695003726286
  verification_gap: 1.2173922296354611e-05
solver:
  name: ipopt
  status: Solve_Succeeded
  converged: true
  iterations: 23
  solve_time: 1.1787326769990614
  build_time: 0.0
on_limit_fraction:
- 0.684
- 0.003
on_limit_tol: 0.001
