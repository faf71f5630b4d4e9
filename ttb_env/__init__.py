"""ttb_env: train–track–bridge dynamics and suspension-control environments.

Physics: the substructure (component-mode synthesis) method of Biondi,
Muscolino & Sofi (2005), see ``docs/method.md``.  SI units throughout.
"""

from .params import (BridgeParams, FullCarVehicle, RigidCarVehicle, Scenario, SolverParams, SprungMassVehicle,
                     TrackParams, TrainParams, load_scenario, paper_car, paper_sprung, save_scenario)
from .solver.cms import CMSSolver
from .solver.passage import SimulationResult, simulate
from .solver.fem import FESolver, simulate_fe

__version__ = "0.1.0"

__all__ = [
    "BridgeParams", "TrackParams", "SprungMassVehicle", "RigidCarVehicle", "FullCarVehicle", "TrainParams",
    "SolverParams", "Scenario", "paper_sprung", "paper_car", "load_scenario", "save_scenario",
    "CMSSolver", "SimulationResult", "simulate", "FESolver", "simulate_fe",
]

from .envs import register_envs as _register_envs  # noqa: E402

_register_envs()
