# Physical-limit bound written by `tdectl bound` (tdectl_ros.bound).
# RMSE in rad of the verified trajectory; windows on the control samples.
kind: tdectl_bound_summary
version: 1
config: anticipating.yaml, case w1.2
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
    - 0.0810747956640606
    - 0.019676321088264292
  from_2s:
    label: t >= 2 s
    start: 2.0
    end: 10.0
    samples: 8000
    rmse:
    - 0.09023392417093781
    - 0.021795755460659223
  from_4s:
    label: 4 <= t < T
    start: 4.0
    end: 10.0
    samples: 6000
    rmse:
    - 0.09763271277410554
    - 0.02350502610691007
optimiser:
  objective: 69.60280103537622
  rmse_whole:
  - 0.08107479571658938
  - 0.019676320871822518
  verification_gap: 1.5420325572002014e-08
solver:
  name: ipopt
  status: Solve_Succeeded
  converged: true
  iterations: 25
  solve_time: 1.1787855559996387
  build_time: 0.0
on_limit_fraction:
- 0.722
- 0.007
on_limit_tol: 0.001
