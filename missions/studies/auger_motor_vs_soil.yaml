# Which spindle motor and harmonic-drive ratio lets the auger arm sample which soil within 60 V?
# Every case plans and verifies the whole one-trip mission (base/auger_one_trip.yaml) with the soil
# torque of every point set by the soil axis.
name: auger_motor_vs_soil
description: >-
  Spindle motor (Electro-Craft E-0642 or E-0644, table D.3) × harmonic-drive ratio × soil torque
  at every point (seed 8.2.2: 1.7 N·m dry, 5.1 N·m with rocks; more for clay or a jammed auger),
  planned as the one-trip auger mission.
mission: base/auger_one_trip.yaml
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
    values: [20, 50, 100]
  - path: mission.points.*.soil.torque_Nm
    name: soil_torque_Nm
    values:
      - {value: 1.7, unit: "N*m"}
      - {value: 5.1, unit: "N*m"}
      - {value: 10.0, unit: "N*m"}
      - {value: 20.0, unit: "N*m"}
summary: {x: soil_torque_Nm, y: gear_ratio}
