"""fourbar: model-based and learning control of the thesis's four-bar parallel robot.

A thin binding of the Rust workspace: the robot model, its trajectories, the experiment
runner and the run logs, vectorised over numpy arrays, plus the thesis's figures
(:mod:`fourbar.plot`, ``python -m fourbar.figures OUTDIR``).

>>> import numpy as np
>>> import fourbar
>>> robot = fourbar.Robot()                       # thesis Table 2.1
>>> robot.grashof
'crank_rocker'
>>> theta = np.linspace(0.0, np.pi, 4)
>>> tau = robot.inverse_dynamics(theta, 2.0, 10.0)  # broadcast: scalars against arrays
>>> tau.shape, tau.dtype
((4,), dtype('float64'))
>>> bool(np.allclose(robot.forward_dynamics(theta, 2.0, tau), 10.0))
True
>>> move = fourbar.Poly7(0.0, np.pi, 0.5)
>>> float(move.sample(0.25).pos_rad)              # half-way at mid-move
1.5707963267948966
>>> fourbar.IlcCycle().period_s                   # td + 0.5 + 2 td + 0.5 + td, td = 0.5 s
3.0
"""

from ._analysis import (
    Analysis,
    Band,
    FrequencyReport,
    FrequencyRow,
    LiftedReport,
    PredictedIteration,
    Prediction,
)
from ._api import analyze, config, read_log, simulate
from ._identification import Identification, identify
from ._fourbar import (
    ConfigError,
    FourbarModelError,
    IlcCycle,
    Kinematics,
    Mechanism,
    Poly7,
    Robot,
    Setpoints,
    SimulationError,
    __version__,
)
from ._result import SimResult
from ._sweep import Grid, MonteCarlo, sweep

__all__ = [
    "Analysis",
    "Band",
    "ConfigError",
    "FourbarModelError",
    "FrequencyReport",
    "FrequencyRow",
    "Grid",
    "Identification",
    "IlcCycle",
    "Kinematics",
    "LiftedReport",
    "Mechanism",
    "MonteCarlo",
    "Poly7",
    "PredictedIteration",
    "Prediction",
    "Robot",
    "Setpoints",
    "SimResult",
    "SimulationError",
    "__version__",
    "analyze",
    "config",
    "identify",
    "read_log",
    "simulate",
    "sweep",
]
