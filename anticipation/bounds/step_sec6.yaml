# Physical-limit bound written by `tdectl bound` (tdectl_ros.bound).
# RMSE in rad of the verified trajectory; windows on the control samples.
kind: tdectl_bound_summary
version: 1
config: anticipating.yaml, case step_sec6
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
    - 15.87291572188287
    - 61.5302093564277
  from_2s:
    label: t >= 2 s
    start: 2.0
    end: 10.0
    samples: 8000
    rmse:
    - 17.74638768375827
    - 68.79286406653544
  from_4s:
    label: 4 <= t < T
    start: 4.0
    end: 10.0
    samples: 6000
    rmse:
    - 20.491722261980353
    - 79.43515659716695
optimiser:
  objective: 87.35444484237131
  rmse_whole:
  - 0.09084307056979803
  - 0.02197682901803242
  verification_gap: 140.6774802958608
solver:
  name: ipopt
  status: Solve_Succeeded
  converged: true
  iterations: 20
  solve_time: 0.9567017189983744
  build_time: 0.0
on_limit_fraction:
- 0.546
- 0.01
on_limit_tol: 0.001
