"""The operating-map wing: two-parameter loci of folds, period doublings and grazings.

Each locus is continued in (ω̄, p) by pseudo-arclength on its defining system (the
shooting defect plus a bordered scalar of Φ ∓ I, or the orbit's extremum at ±1), with
derivatives by forward-mode autodiff through the event-segmented flow; events along a locus
(cusps, extrema in p, grazing–fold and grazing–flip points) are refined. It builds on the
study (parameter names), response, continuation, engine and model wings.
"""

from ._locus import LocusSettings
from ._map import MapError, operating_map
from ._result import Locus, LocusEvent, OperatingMap
