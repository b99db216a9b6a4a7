# Which spindle motor and harmonic-drive ratio lets the auger arm drill which soil within 60 V?
# Closed-form steady drilling (planner.batch.cases:auger_drill_case), the mission planner's own
# model (planner.mission.drilling): the spindle motor against the soil torque through the gear,
# the vertical axis feeding at the auger's lead against the thrust, as fast as the planning
# limits (V_max and I_peak less the 10 % headroom and the feedback reserve) and the rated speed
# allow; feasible when both motors also stay within their continuous current. Fast: a screen
# before planning whole missions (see auger_motor_vs_soil.yaml).
name: auger_drill_screen
description: >-
  Auger-arm spindle motor (Electro-Craft E-0642 or E-0644, table D.3) × harmonic-drive ratio ×
  soil torque (seed 8.2.2: 1.7 N·m dry, 5.1 N·m with rocks; up to 40 N·m for a jammed or
  clay-bound auger). Drilling time to 140 mm, and where the continuous current binds.
case_function: planner.batch.cases:auger_drill_case
sampling: {method: grid}
axes:
  - name: spindle_motor
    choices:
      - label: E-0642
        set:
          models.auger_arm.joints.spindle.motor.model: Electro-Craft E-0642
      - label: E-0644
        set:
          models.auger_arm.joints.spindle.motor.model: Electro-Craft E-0644
          models.auger_arm.joints.spindle.motor.Km_Nm_per_A: {value: 0.30958, unit: "N*m/A"}
          models.auger_arm.joints.spindle.motor.Kb_V_s_per_rad: {value: 0.30940, unit: "V*s/rad"}
          models.auger_arm.joints.spindle.motor.Ra_ohm: 1.5
          models.auger_arm.joints.spindle.motor.J_rotor_kg_m2: 2.599e-4
          models.auger_arm.joints.spindle.motor.I_peak_A: 22.0
          models.auger_arm.joints.spindle.motor.tau_cont_stall_Nm: {value: 192.0, unit: oz-in}
          models.auger_arm.joints.spindle.motor.tau_peak_Nm: {value: 960.0, unit: oz-in}
          models.auger_arm.joints.spindle.motor.no_load_speed_rad_per_s: {value: 1850.0, unit: rpm}
          models.auger_arm.joints.spindle.motor.damping_Nm_s_per_rad: {value: 2.56, unit: oz-in/krpm}
  - path: models.auger_arm.joints.spindle.transmission.ratio
    name: gear_ratio
    values: [10, 20, 30, 50, 100]
  - path: case.soil_torque_Nm
    name: soil_torque_Nm
    range: {low: 1.0, high: 40.0, unit: "N*m", steps: 12, log: true}
summary: {x: soil_torque_Nm, y: gear_ratio}
