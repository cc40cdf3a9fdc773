# Physical-limit bound written by `tdectl bound` (tdectl_ros.bound).
# RMSE in rad of the verified trajectory; windows on the control samples.
kind: tdectl_bound_summary
version: 1
config: anticipating.yaml, case j2const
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
    - 0.025710147392914863
    - 0.007933932226290807
  from_2s:
    label: t >= 2 s
    start: 2.0
    end: 10.0
    samples: 8000
    rmse:
    - 0.024779040334545924
    - 0.00812111073845603
  from_4s:
    label: 4 <= t < T
    start: 4.0
    end: 10.0
    samples: 6000
    rmse:
    - 0.02461151198291237
    - 0.008544845651356789
optimiser:
  objective: 7.0619147272843374
  rmse_whole:
  - 0.025725857313911263
  - 0.006661211465845482
  verification_gap: 0.026204667731535236
solver:
  name: ipopt
  status: Solve_Succeeded
  converged: true
  iterations: 23
  solve_time: 0.9955886480020126
  build_time: 0.0
on_limit_fraction:
- 0.618
- 0.001
on_limit_tol: 0.001
