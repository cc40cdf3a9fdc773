# Physical-limit bound written by `tdectl bound` (tdectl_ros.bound).
# RMSE in rad of the verified trajectory; windows on the control samples.
kind: tdectl_bound_summary
version: 1
config: anticipating.yaml, case dist0.5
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
    - 0.008378455373230636
    - 0.0024362440935950373
  from_2s:
    label: t >= 2 s
    start: 2.0
    end: 10.0
    samples: 8000
    rmse:
    - 0.004408093916112563
    - 0.0011268712077817109
  from_4s:
    label: 4 <= t < T
    start: 4.0
    end: 10.0
    samples: 6000
    rmse:
    - 0.004408085491768688
    - 0.001126886725188212
optimiser:
  objective: 0.7613379911664029
  rmse_whole:
  - 0.008378460658651637
  - 0.002436225791684177
  verification_gap: 3.882789533227182e-06
solver:
  name: ipopt
  status: Solve_Succeeded
  converged: true
  iterations: 24
  solve_time: 1.0627472560008755
  build_time: 0.0
on_limit_fraction:
- 0.295
- 0.002
on_limit_tol: 0.001
