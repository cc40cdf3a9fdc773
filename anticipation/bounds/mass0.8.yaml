# Physical-limit bound written by `tdectl bound` (tdectl_ros.bound).
# RMSE in rad of the verified trajectory; windows on the control samples.
kind: tdectl_bound_summary
version: 1
config: anticipating.yaml, case mass0.8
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
    - 0.012518329181932245
    - 0.0034416163747714086
  from_2s:
    label: t >= 2 s
    start: 2.0
    end: 10.0
    samples: 8000
    rmse:
    - 0.010491943756597644
    - 0.0026892358618750473
  from_4s:
    label: 4 <= t < T
    start: 4.0
    end: 10.0
    samples: 6000
    rmse:
    - 0.01049043428679716
    - 0.002687842175097394
optimiser:
  objective: 1.685503069093003
  rmse_whole:
  - 0.012517806647476325
  - 0.003443083450295372
  verification_gap: 0.00025552513504134566
solver:
  name: ipopt
  status: Solve_Succeeded
  converged: true
  iterations: 22
  solve_time: 1.0233456789974298
  build_time: 0.0
on_limit_fraction:
- 0.259
- 0.002
on_limit_tol: 0.001
