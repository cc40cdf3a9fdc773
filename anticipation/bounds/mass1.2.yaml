# Physical-limit bound written by `tdectl bound` (tdectl_ros.bound).
# RMSE in rad of the verified trajectory; windows on the control samples.
kind: tdectl_bound_summary
version: 1
config: anticipating.yaml, case mass1.2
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
    - 0.0466837196999542
    - 0.011863206213495273
  from_2s:
    label: t >= 2 s
    start: 2.0
    end: 10.0
    samples: 8000
    rmse:
    - 0.04660796031957814
    - 0.011673550016110692
  from_4s:
    label: 4 <= t < T
    start: 4.0
    end: 10.0
    samples: 6000
    rmse:
    - 0.04612702586308917
    - 0.011540652300101064
optimiser:
  objective: 23.201053462678477
  rmse_whole:
  - 0.04668372513106609
  - 0.011863184823432257
  verification_gap: 3.298450728217439e-06
solver:
  name: ipopt
  status: Solve_Succeeded
  converged: true
  iterations: 23
  solve_time: 1.0041452769983152
  build_time: 0.0
on_limit_fraction:
- 0.879
- 0.004
on_limit_tol: 0.001
