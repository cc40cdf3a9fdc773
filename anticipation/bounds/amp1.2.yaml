# Physical-limit bound written by `tdectl bound` (tdectl_ros.bound).
# RMSE in rad of the verified trajectory; windows on the control samples.
kind: tdectl_bound_summary
version: 1
config: anticipating.yaml, case amp1.2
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
    - 0.023350875251123625
    - 0.012624069291634924
  from_2s:
    label: t >= 2 s
    start: 2.0
    end: 10.0
    samples: 8000
    rmse:
    - 0.022380343908933235
    - 0.00561402818483003
  from_4s:
    label: 4 <= t < T
    start: 4.0
    end: 10.0
    samples: 6000
    rmse:
    - 0.022324441002583253
    - 0.005596794380747274
optimiser:
  objective: 7.046305004735391
  rmse_whole:
  - 0.023350875257468283
  - 0.01262406927989921
  verification_gap: 3.81433956642141e-09
solver:
  name: ipopt
  status: Solve_Succeeded
  converged: true
  iterations: 24
  solve_time: 1.1040446129991324
  build_time: 0.0
on_limit_fraction:
- 0.403
- 0.006
on_limit_tol: 0.001
