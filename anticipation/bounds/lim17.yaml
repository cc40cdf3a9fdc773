# Physical-limit bound written by `tdectl bound` (tdectl_ros.bound).
# RMSE in rad of the verified trajectory; windows on the control samples.
kind: tdectl_bound_summary
version: 1
config: anticipating.yaml, case lim17
joints:
- joint1
- joint2
control_period: 0.001
grid: 0.01
duration: 10.0
samples: 10000
limits:
  effort_min:
  - -17.0
  - -17.0
  effort_max:
  - 17.0
  - 17.0
windows:
  whole:
    label: 0 <= t < T
    start: 0.0
    end: 10.0
    samples: 10000
    rmse:
    - 0.012652081381522068
    - 0.0034803791671333783
  from_2s:
    label: t >= 2 s
    start: 2.0
    end: 10.0
    samples: 8000
    rmse:
    - 0.01059814904436571
    - 0.002713232833602776
  from_4s:
    label: 4 <= t < T
    start: 4.0
    end: 10.0
    samples: 6000
    rmse:
    - 0.010595115959219997
    - 0.002712234270197019
optimiser:
  objective: 1.7218820242554291
  rmse_whole:
  - 0.012652080580741484
  - 0.003480382077296573
  verification_gap: 3.7685082743266207e-07
solver:
  name: ipopt
  status: Solve_Succeeded
  converged: true
  iterations: 21
  solve_time: 1.006276866999542
  build_time: 0.0
on_limit_fraction:
- 0.274
- 0.002
on_limit_tol: 0.001
