"""Summaries of machine descriptions as plain JSON (``planner model NAME --json`` and
``GET /v1/models/{name}``)."""

from __future__ import annotations

from pydantic import JsonValue

from planner.machines.schema import ArmModel, VehicleModel

__all__ = ["arm_summary", "model_document"]


def arm_summary(arm: ArmModel) -> dict[str, JsonValue]:
    """The JSON summary of an arm: name, joints with limits and motor constants (SI)."""
    return {
        "name": arm.name,
        "kind": arm.kind,
        "joints": [
            {
                "name": j.name,
                "type": j.type,
                "unit": j.unit,
                "lower": j.lower.v,
                "upper": j.upper.v,
                "continuous": j.continuous,
                "motor_rad_per_joint_unit": j.motor_rad_per_joint_unit,
                "motor": {
                    "model": j.motor.model,
                    "Km": j.motor.Km_Nm_per_A.v,
                    "Kb": j.motor.Kb_V_s_per_rad.v,
                    "Ra": j.motor.Ra_ohm.v,
                    "La": j.motor.La_H.v,
                    "V_max": j.motor.V_max_V.v,
                    "I_peak": j.motor.I_peak_A.v,
                    "I_cont": j.motor.I_cont_A,
                },
                "friction": {k: q.v for k, q in j.friction},
            }
            for j in arm.joints
        ],
        "payload_capacity_kg": arm.payload.capacity_kg.v,
        "tool": arm.tool.name,
    }


def model_document(model: ArmModel | VehicleModel, full: bool = False) -> dict[str, JsonValue]:
    """``planner model --json``: an arm's summary (:func:`arm_summary`), or with ``full`` (and
    always for a vehicle) every field with its source."""
    if full or isinstance(model, VehicleModel):
        return model.model_dump()
    return arm_summary(model)
