"""Wrist controller: the nominal model with analytical Jacobians,
successive-linearisation MPC on PIQP (or cvxpy, or DAQP on the condensed form), PD + gravity
feed-forward, and the MPCController FMU. Solvers are imported only when a controller is built."""
from controller_fmu.controller import ControlStep, MpcCore, PdCore, make_controller
from controller_fmu.model import AffineModel, NominalModel
from controller_fmu.nominal_model import NominalWristModel
from controller_fmu.qp import QpStatus
from controller_fmu.settings import ControllerSettings

__all__ = ["AffineModel", "ControlStep", "ControllerSettings", "MpcCore", "NominalModel", "NominalWristModel",
           "PdCore", "QpStatus", "make_controller"]
