"""The design wing: exact gradients of results with respect to design parameters.

Sensitivities of the resonance peak and of the folds by implicit differentiation of the
converged orbit (forward mode through the event-segmented flow), their tables in named
physical parameters, and `minimize_peak`. It builds on the response, continuation,
engine and model wings.
"""

from ._design import design_sensitivities, design_sensitivity, fold_gradients, select_peak
from ._minimize_peak import PeakDesign, minimize_peak
from ._results import DesignSensitivity, FoldGradient, SensitivityError
