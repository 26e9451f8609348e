"""Mass of the simulated robot, from the configuration alone (no pybullet).

Shared by the simulator's model (sim/model.py builds the URDF with these masses) and the
kinematic harness (kinematic_plant.py: the friction limit of a stance tip).
"""
from __future__ import annotations

__all__ = ["INTERSEGMENT_LINK_MASS_KG", "total_mass"]

#: Mass of each of the two small links inside an intersegment joint (pitch, then yaw) [kg]:
#: not in Table I, which has massless passive joints; see sim/model.py for their inertia.
INTERSEGMENT_LINK_MASS_KG = 0.05


def total_mass(cfg) -> float:
    """Mass of the simulated robot [kg]: Table I x N plus the intersegment links."""
    r = cfg.robot
    leg = r.link1.mass_kg + r.link2.mass_kg + r.link3.mass_kg + r.tip.mass_kg
    return r.segments * (r.trunk.mass_kg + 2 * leg) + (r.segments - 1) * INTERSEGMENT_LINK_MASS_KG
