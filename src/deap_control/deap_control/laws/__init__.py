"""Force-control laws of the DEAP bench, pure Python (no rclpy).

* :class:`ControlLaw`: the interface of every law (:mod:`.base`); laws are
  found by name in the entry-point group ``deap_control.laws``
  (:mod:`.registry`).
* :class:`PidController` (``pid``): the standard PID of the paper's Eqs. 10–11.
* :class:`NonlinearController` (``nonlinear``): the proposed controller of Eqs. 16–19.
* :class:`FeedforwardController` (``feedforward``): the film model's inverse
  (Eqs. 1, 9, 12, 13) applied at once, plus the nonlinear law's scaled PID.
* :class:`CreepCompensatedController` (``creep_compensated``): the nonlinear
  law plus a Prony-model feed-forward of the film's viscoelastic creep (Figs. 10–11).

Each law is one class in one module that composes its step from the parts
of this package, each in a module named for what it holds:

* :mod:`.pid_core`: :class:`PidGains` and :class:`~.pid_core.PidCore`, the
  discrete PID of Eq. 11 (filtered derivative, integral, back-calculation);
* :mod:`.sample_clock`: the sample period from the load-cell stamps;
* :mod:`.limits`: :class:`OutputLimits` on the command;
* :mod:`.gain_schedule`: the factor √(z/F) of Eqs. 16–17 and :class:`NonlinearSettings`;
* :mod:`.amplifier`: the amplifier-offset compensation of Eq. 18 (Eq. 12 inverted);
* :mod:`.film_model`: the film model's thickness table and its inverse (Eqs. 1, 9, 13);
* :mod:`.creep_compensation`: the Prony-series creep predictor and its voltage correction;
* :mod:`.setpoint_shaping`: the feedforward law's set-point transition and reference;
* :mod:`.filters`: the first-order low-pass;
* :mod:`.law_parts`: the frame of every law's step, which each law holds as one
  attribute (:class:`~.law_parts.PidParts`: the PID core, the sample clock, the
  limits and the last command; :class:`~.law_parts.NonlinearParts`: those, the
  factor of Eqs. 16–17 and the compensation of Eq. 18).

Each law takes one load-cell sample per call, ``update(setpoint_n,
measured_force_n, stamp_s)``, and returns a :class:`ControlOutput` holding
every field of ``deap_msgs/ControllerState`` that the law computes.
"""

from .base import ControlLaw, ControlOutput, LawContext, default_params
from .creep import CreepCompensatedController
from .creep_compensation import CreepPredictor
from .feedforward import FeedforwardController
from .film_model import ThicknessModel, ThicknessTable
from .gain_schedule import NonlinearSettings
from .limits import OutputLimits
from .nonlinear import NonlinearController
from .pid import PidController
from .pid_core import PidGains
from .registry import ENTRY_POINT_GROUP, LawEntry, LawRegistry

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
