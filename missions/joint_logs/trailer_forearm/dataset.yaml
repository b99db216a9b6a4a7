joint: forearm
description: 'made by planner.ident.example (seed 1993, hidden effect: none); single
  joint, others locked; voltage with noise, angle from the motor encoder'
motor:
  Km_Nm_per_A: 0.083609
  Kb_V_s_per_rad: 0.083079
  Ra_ohm: 0.34
  J_rotor_kg_m2: 0.00010027
transmission:
  kind: harmonic_drive
  ratio: 100.0
encoder_counts_per_motor_rev: 400
sample_period_s: 0.001
runs:
- step_p025.csv
- step_n025.csv
- step_p035.csv
- step_n035.csv
- step_p050.csv
- step_n050.csv
- step_p075.csv
- step_n075.csv
- step_p100.csv
- step_n100.csv
- triangle.csv
- chirp.csv
- random_steps.csv
