"""The simulator: ground and terrain, RK4 on the manifold, the multi-rate loop, scenarios, CLI."""

from sim.dynamics import ContactState, Dynamics
from sim.ground import GroundModel, GroundParams, stribeck_coefficient
from sim.integrator import rk4_step
from sim.metrics import compute_metrics, write_metrics
from sim.scenario import Scenario, load_scenario, parse_scenario
from sim.simulator import SimulationLimits, Simulator
from sim.terrain import GROUND, NO_CONTACT, Box, Contact, Terrain

__all__ = [
    "GROUND",
    "NO_CONTACT",
    "Box",
    "Contact",
    "ContactState",
    "Dynamics",
    "GroundModel",
    "GroundParams",
    "Scenario",
    "SimulationLimits",
    "Simulator",
    "Terrain",
    "compute_metrics",
    "load_scenario",
    "parse_scenario",
    "rk4_step",
    "stribeck_coefficient",
    "write_metrics",
]
