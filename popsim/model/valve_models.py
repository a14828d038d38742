"""The valve models as data: what each can do, declared once, so that code branches on a
model's capabilities and never on its name (MODEL.md, Valve models).

A model's kernel code is its position in VALVE_MODEL_TABLE; kernels/layout.py derives from this
table the per-code capability tuples the kernels read. A new model that combines existing laws
is one row here; a new flow or leaflet law is one kernel module plus the branch in
kernels/rhs.py (valve_flow) or kernels/constants.py (leaflet gain) that selects it. Base layer:
plain Python.
"""

from __future__ import annotations

from dataclasses import dataclass

from popsim.errors import InputError

PAPER = "Laubscher, Liebenberg & Herbst 2022"
FLOW_LAWS = ("orifice", "nozzle")
LEAFLET_GAINS = ("none", "force_coefficient", "geometry")
OPENINGS = ("ar_max", "theta_max")


@dataclass(frozen=True)
class ValveModel:
    name: str
    description: str
    source: str
    has_leaflets: bool  # leaflet angle and angular velocity are states; stops are events
    flow_law: str       # "orifice": Q = CQ A_r sqrt|dP| (eq. korak_q); "nozzle": momentum
    #                     balance with losses and Colebrook friction (eqs. nozzle_*)
    leaflet_gain: str   # "none"; "force_coefficient": Kp (eq. korak_force); "geometry":
    #                     133.3 A_base L / I_o from the cusp's mass (eq. new_motion_2)
    opening: str        # the parameter that sets how far the valve opens: ar_max (fixed area
    #                     ratio while dP > 0) or theta_max (the opening stop angle)

    def __post_init__(self):
        if self.flow_law not in FLOW_LAWS:
            raise ValueError(f"{self.name}: flow_law must be one of {FLOW_LAWS}")
        if self.leaflet_gain not in LEAFLET_GAINS or \
                (self.leaflet_gain == "none") == self.has_leaflets:
            raise ValueError(f"{self.name}: a model with leaflets needs a leaflet gain, "
                             "one without none")
        if self.opening != ("theta_max" if self.has_leaflets else "ar_max"):
            raise ValueError(f"{self.name}: leaflets open to theta_max, a fixed orifice to ar_max")
        if self.flow_law == "nozzle" and not self.has_leaflets:
            raise ValueError(f"{self.name}: the nozzle law needs the leaflet geometry")


VALVE_MODEL_TABLE: tuple[ValveModel, ...] = (
    ValveModel("M1", "orifice: open at Ar_max while dP > 0, else closed",
               f"Korakianitis & Shi 2006; {PAPER}, valve model 1",
               has_leaflets=False, flow_law="orifice", leaflet_gain="none", opening="ar_max"),
    ValveModel("M2", "leaflet-angle dynamics with an orifice flow",
               f"Korakianitis & Shi 2006; {PAPER}, valve model 2",
               has_leaflets=True, flow_law="orifice", leaflet_gain="force_coefficient",
               opening="theta_max"),
    ValveModel("M3", "leaflet inertia from geometry, nozzle losses with Colebrook friction",
               f"{PAPER}, valve model 3 (the paper's model)",
               has_leaflets=True, flow_law="nozzle", leaflet_gain="geometry",
               opening="theta_max"),
)


def valve_models() -> dict[str, ValveModel]:
    """The models by name, in the table's order."""
    return {model.name: model for model in VALVE_MODEL_TABLE}


def valve_model(name: str) -> ValveModel:
    """The model called ``name`` (any case); InputError naming the choices otherwise."""
    models = valve_models()
    key = str(name).upper()
    if key not in models:
        raise InputError("valve", "one of " + ", ".join(models), name)
    return models[key]


def valve_model_code(name: str) -> int:
    """The kernels' code of the model called ``name``: its row in VALVE_MODEL_TABLE."""
    return VALVE_MODEL_TABLE.index(valve_model(name))
