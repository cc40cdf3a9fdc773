# Physical-limit bound written by `tdectl bound` (tdectl_ros.bound).
# RMSE in rad of the verified trajectory; windows on the control samples.
kind: tdectl_bound_summary
version: 1
config: anticipating.yaml, case w0.8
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
    - 0.03553657902537874
    - 0.00871060325601339
  from_2s:
    label: t >= 2 s
    start: 2.0
    end: 10.0
    samples: 8000
    rmse:
    - 0.033071240354143876
    - 0.008211641422836959
  from_4s:
    label: 4 <= t < T
    start: 4.0
    end: 10.0
    samples: 6000
    rmse:
    - 0.02633987630747907
    - 0.006491991613772075
optimiser:
  objective: 13.387230578792513
  rmse_whole:
  - 0.035536576831275445
  - 0.008710612205471409
  verification_gap: 6.49486204151728e-07
solver:
  name: ipopt
  status: Solve_Succeeded
  converged: true
  iterations: 24
  solve_time: 1.1822342819978076
  build_time: 0.0
on_limit_fraction:
- 0.517
- 0.003
on_limit_tol: 0.001
