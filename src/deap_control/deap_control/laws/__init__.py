"""Force-control laws of the DEAP bench, pure Python (no rclpy).

* :class:`ControlLaw`: the interface of every law (:mod:`.base`); laws are
  found by name in the entry-point group ``deap_control.laws``
  (:mod:`.registry`).
* :class:`PidController` (``pid``): the standard PID of the paper's Eqs. 10–11.
* :class:`NonlinearController` (``nonlinear``): the proposed controller of Eqs. 16–19.
* :class:`FeedforwardController` (``feedforward``): the film model's inverse
  (Eqs. 1, 9, 12, 13) applied at once, plus a PID scaled like the nonlinear law's.
* :class:`CreepCompensatedController` (``creep_compensated``): the nonlinear
  law plus a Prony-model feed-forward of the film's viscoelastic creep (Figs. 10–11).

Each takes one load-cell sample per call, ``update(setpoint_n,
measured_force_n, stamp_s)``, and returns a :class:`ControlOutput` holding
every field of ``deap_msgs/ControllerState`` that the law computes.
"""

from .base import ControlLaw, LawContext, default_params
from .limits import OutputLimits
from .nonlinear import NonlinearController, NonlinearSettings, ThicknessModel, ThicknessTable
from .pid import ControlOutput, PidController, PidGains
from .registry import ENTRY_POINT_GROUP, LawEntry, LawRegistry
from .creep import CreepCompensatedController, CreepPredictor  # noqa: E402  (built on the above)
from .feedforward import FeedforwardController  # noqa: E402

__all__ = [
    'ControlLaw',
    'ControlOutput',
    'CreepCompensatedController',
    'CreepPredictor',
    'ENTRY_POINT_GROUP',
    'FeedforwardController',
    'LawContext',
    'LawEntry',
    'LawRegistry',
    'NonlinearController',
    'NonlinearSettings',
    'OutputLimits',
    'PidController',
    'PidGains',
    'ThicknessModel',
    'ThicknessTable',
    'default_params',
]
