# EMPS: a real electro-mechanical positioning axis (DC motor, ball screw, load), a public
# identification benchmark: A. Janot, M. Gautier, M. Brunot, "Data Set and Reference Models of
# EMPS", Workshop on Nonlinear System Identification Benchmarks, Eindhoven, 2019.
# The data are read where they lie (read-only); paths are relative to this file.
description: >-
  EMPS estimation run (trapezoidal speed profiles back and forth) and validation run (the same
  with pulses added at the plant input), 1 kHz, closed loop with the benchmark's PD controller.
joint:
  name: emps
  kind: prismatic
  transmission: {kind: ball_screw, lead_m_per_rev: 0.0025}   # README: 2.5 mm per turn
input:
  kind: force
  drive_gain: 35.15          # gtau, N/V (MAT scalar; PDF eq. 7)
  drive_gain_unit: N/V
  saturation: 10.0           # V (PDF: viradm = 10)
encoder:
  counts_per_motor_rev: 50000   # 12500 lines, quadrature (PDF 2.2): 5e-8 m at the load
controller:
  kind: pd
  form: cascade
  kp: 160.18                 # 1/s
  kv: 243.45                 # V/(m/s)
  speed_estimate: two_sample_average
  output_limit: 10.0
  law: "vir = kv*(kp*(qg - qm) - dqm), dqm from qf = (qm(k) + qm(k-1))/2 (PDF eq. 6, 2.2)"
runs:
  - file: ../../../shared/datasets/real/emps/DATA_EMPS.mat
    name: DATA_EMPS
    columns: {time: t, input: vir, position: qm, reference: qg}
    units: {time: s, input: V, position: m, reference: m}
    position_side: motor     # motor encoder, given in load metres
    role: fit
  - file: ../../../shared/datasets/real/emps/DATA_EMPS_PULSES.mat
    name: DATA_EMPS_PULSES
    # The logged pulses enter vir as volts (vir - law = 1.01 * pulses_N in the file), so they
    # are read in V despite their name.
    columns: {time: t, input: vir, position: qm, reference: qg, pulses: pulses_N}
    units: {time: s, input: V, position: m, reference: m, pulses: V}
    position_side: motor
    role: test
