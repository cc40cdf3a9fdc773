# Physical-limit bound written by `tdectl bound` (tdectl_ros.bound).
# RMSE in rad of the verified trajectory; windows on the control samples.
kind: tdectl_bound_summary
version: 1
config: anticipating.yaml, case w0.5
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
    - 0.03018629492861269
    - 0.025468612595361595
  from_2s:
    label: t >= 2 s
    start: 2.0
    end: 10.0
    samples: 8000
    rmse:
    - 0.02359048378057794
    - 0.0055403213458393155
  from_4s:
    label: 4 <= t < T
    start: 4.0
    end: 10.0
    samples: 6000
    rmse:
    - 0.024756265081413514
    - 0.00587653715141736
optimiser:
  objective: 15.598602178423008
  rmse_whole:
  - 0.030186160795662137
  - 0.02546872423700745
  verification_gap: 0.00026006183851018383
solver:
  name: ipopt
  status: Solve_Succeeded
  converged: true
  iterations: 20
  solve_time: 0.9504495779983699
  build_time: 0.0
on_limit_fraction:
- 0.343
- 0.009
on_limit_tol: 0.001
