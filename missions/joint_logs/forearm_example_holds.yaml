# The shared forearm_example set (old joint-log format) described with a hold per run. Its
# README: "voltage steps of several sizes in both senses (start at rest, step at 0.1 s, off at
# 1.0 s), a slow triangle, a chirp and random steps", the voltage "applied by a DC supply (with a
# little measurement noise)". The step programs switch at sample instants (held); the triangle
# and the chirp are continuous signals sampled (interpolated); the random steps switch between
# samples, whose instants the samples do not hold (interpolated: the unbiased guess).
# Paths are relative to this file (the data are read where they lie).
description: shared forearm_example, the input's reconstruction given per run
joint:
  name: forearm
  kind: revolute
  transmission: {kind: harmonic_drive, ratio: 100.0}
input:
  kind: voltage
  hold: zoh
  motor: {Km_Nm_per_A: 0.083609, Kb_V_s_per_rad: 0.083079, Ra_ohm: 0.34, J_rotor_kg_m2: 0.00010027}
encoder:
  counts_per_motor_rev: 400
sample_period_s: 0.001
runs:
  - file: ../../../shared/datasets/joint_logs/forearm_example/step_p025.csv
    name: step_p025.csv
    columns: {time: time_s, input: voltage_V, position: motor_angle_rad}
    position_side: motor
    hold: zoh
  - file: ../../../shared/datasets/joint_logs/forearm_example/step_n025.csv
    name: step_n025.csv
    columns: {time: time_s, input: voltage_V, position: motor_angle_rad}
    position_side: motor
    hold: zoh
  - file: ../../../shared/datasets/joint_logs/forearm_example/step_p035.csv
    name: step_p035.csv
    columns: {time: time_s, input: voltage_V, position: motor_angle_rad}
    position_side: motor
    hold: zoh
  - file: ../../../shared/datasets/joint_logs/forearm_example/step_n035.csv
    name: step_n035.csv
    columns: {time: time_s, input: voltage_V, position: motor_angle_rad}
    position_side: motor
    hold: zoh
  - file: ../../../shared/datasets/joint_logs/forearm_example/step_p050.csv
    name: step_p050.csv
    columns: {time: time_s, input: voltage_V, position: motor_angle_rad}
    position_side: motor
    hold: zoh
  - file: ../../../shared/datasets/joint_logs/forearm_example/step_n050.csv
    name: step_n050.csv
    columns: {time: time_s, input: voltage_V, position: motor_angle_rad}
    position_side: motor
    hold: zoh
  - file: ../../../shared/datasets/joint_logs/forearm_example/step_p075.csv
    name: step_p075.csv
    columns: {time: time_s, input: voltage_V, position: motor_angle_rad}
    position_side: motor
    hold: zoh
  - file: ../../../shared/datasets/joint_logs/forearm_example/step_n075.csv
    name: step_n075.csv
    columns: {time: time_s, input: voltage_V, position: motor_angle_rad}
    position_side: motor
    hold: zoh
  - file: ../../../shared/datasets/joint_logs/forearm_example/step_p100.csv
    name: step_p100.csv
    columns: {time: time_s, input: voltage_V, position: motor_angle_rad}
    position_side: motor
    hold: zoh
  - file: ../../../shared/datasets/joint_logs/forearm_example/step_n100.csv
    name: step_n100.csv
    columns: {time: time_s, input: voltage_V, position: motor_angle_rad}
    position_side: motor
    hold: zoh
  - file: ../../../shared/datasets/joint_logs/forearm_example/triangle.csv
    name: triangle.csv
    columns: {time: time_s, input: voltage_V, position: motor_angle_rad}
    position_side: motor
    hold: linear
  - file: ../../../shared/datasets/joint_logs/forearm_example/chirp.csv
    name: chirp.csv
    columns: {time: time_s, input: voltage_V, position: motor_angle_rad}
    position_side: motor
    hold: linear
  - file: ../../../shared/datasets/joint_logs/forearm_example/random_steps.csv
    name: random_steps.csv
    columns: {time: time_s, input: voltage_V, position: motor_angle_rad}
    position_side: motor
    hold: linear
