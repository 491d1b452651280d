"""mrctrl: modelling and control design of multirotor UAVs (the core model)."""
from .airframe import Airframe, Rotor
from .errors import AirframeError, InputError, MrctrlError, NoHoverError, SolverError, UnknownPresetError

__all__ = ["Airframe", "Rotor", "AirframeError", "InputError", "MrctrlError", "NoHoverError", "SolverError",
           "UnknownPresetError"]
