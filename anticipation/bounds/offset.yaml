# Physical-limit bound written by `tdectl bound` (tdectl_ros.bound).
# RMSE in rad of the verified trajectory; windows on the control samples.
kind: tdectl_bound_summary
version: 1
config: anticipating.yaml, case offset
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
    - 0.022187527282303096
    - 0.005666091563386621
  from_2s:
    label: t >= 2 s
    start: 2.0
    end: 10.0
    samples: 8000
    rmse:
    - 0.021198016390335774
    - 0.005232103785132529
  from_4s:
    label: 4 <= t < T
    start: 4.0
    end: 10.0
    samples: 6000
    rmse:
    - 0.021149433571946822
    - 0.005223497743814028
optimiser:
  objective: 5.243796542382415
  rmse_whole:
  - 0.02218691627089167
  - 0.0056674862705333425
  verification_gap: 0.0008243616485996696
solver:
  name: ipopt
  status: Solve_Succeeded
  converged: true
  iterations: 24
  solve_time: 1.138222945999587
  build_time: 0.0
on_limit_fraction:
- 0.543
- 0.003
on_limit_tol: 0.001
