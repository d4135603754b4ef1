"""Modal identification: mode tables, circle fits, data fusion, modal models (§II–III.A)."""

from .circle import CircleFit, circle_fit_mode, fit_circle, rigid_body_constant, sweep_rate
from .fit import ModalFit, fit_modal, fit_plant
from .fusion import FusedMode, fuse_circle_fits, tangential_variance
from .model import ModalModel, ModalStateSpace, Mode, NuisanceTerm
from .spec import ModeSpec, check_modes, load_modes, modes_table, save_modes
from .suggest import suggest_modes

__all__ = [
    "CircleFit",
    "FusedMode",
    "ModalFit",
    "ModalModel",
    "ModalStateSpace",
    "Mode",
    "ModeSpec",
    "NuisanceTerm",
    "check_modes",
    "circle_fit_mode",
    "fit_circle",
    "fit_modal",
    "fit_plant",
    "fuse_circle_fits",
    "load_modes",
    "modes_table",
    "rigid_body_constant",
    "save_modes",
    "suggest_modes",
    "sweep_rate",
    "tangential_variance",
]
