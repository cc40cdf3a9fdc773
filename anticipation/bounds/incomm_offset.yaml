# Physical-limit bound written by `tdectl bound` (tdectl_ros.bound).
# RMSE in rad of the verified trajectory; windows on the control samples.
kind: tdectl_bound_summary
version: 1
config: anticipating.yaml, case incomm_offset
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
    - 0.049877003492964804
    - 0.01292316882605305
  from_2s:
    label: t >= 2 s
    start: 2.0
    end: 10.0
    samples: 8000
    rmse:
    - 0.050476459572526056
    - 0.01306759469394671
  from_4s:
    label: 4 <= t < T
    start: 4.0
    end: 10.0
    samples: 6000
    rmse:
    - 0.04598339806942474
    - 0.011724583980078898
optimiser:
  objective: 26.546918577583394
  rmse_whole:
  - 0.04987709229497566
  - 0.012921591308999676
  verification_gap: 0.0016592826827742102
solver:
  name: ipopt
  status: Solve_Succeeded
  converged: true
  iterations: 24
  solve_time: 1.0657537330007472
  build_time: 0.0
on_limit_fraction:
- 0.561
- 0.002
on_limit_tol: 0.001
