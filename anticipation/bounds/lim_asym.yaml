# Physical-limit bound written by `tdectl bound` (tdectl_ros.bound).
# RMSE in rad of the verified trajectory; windows on the control samples.
kind: tdectl_bound_summary
version: 1
config: anticipating.yaml, case lim_asym
joints:
- joint1
- joint2
control_period: 0.001
grid: 0.01
duration: 10.0
samples: 10000
limits:
  effort_min:
  - -13.0
  - -12.0
  effort_max:
  - 17.0
  - 12.0
windows:
  whole:
    label: 0 <= t < T
    start: 0.0
    end: 10.0
    samples: 10000
    rmse:
    - 0.013554856420903405
    - 0.0045741479738684405
  from_2s:
    label: t >= 2 s
    start: 2.0
    end: 10.0
    samples: 8000
    rmse:
    - 0.01149300669345501
    - 0.0037323890934224994
  from_4s:
    label: 4 <= t < T
    start: 4.0
    end: 10.0
    samples: 6000
    rmse:
    - 0.011490198056276612
    - 0.00373111242495842
optimiser:
  objective: 2.046556659576982
  rmse_whole:
  - 0.01355449695862224
  - 0.004575071382656072
  verification_gap: 0.0001727618858493596
solver:
  name: ipopt
  status: Solve_Succeeded
  converged: true
  iterations: 23
  solve_time: 1.0146450649990584
  build_time: 0.0
on_limit_fraction:
- 0.392
- 0.174
on_limit_tol: 0.001
