"""The elementary operations the models are written with, for numbers and for CasADi.

One formula serves the plant's compiled code and numeric callers alike: each model
function takes an ``ops`` namespace - :data:`NUMPY` (arrays), :data:`SCALAR` (plain
floats, branch-free where NumPy would allocate) or :data:`CASADI` (SX/MX symbols).
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import casadi as ca
import numpy as np

NUMPY = SimpleNamespace(max=np.maximum, min=np.minimum, sign=np.sign, sin=np.sin, atan=np.arctan,
                        exp=np.exp, tanh=np.tanh, fabs=np.abs, sqrt=np.sqrt,
                        if_else=lambda c, a, b: np.where(c, a, b))
SCALAR = SimpleNamespace(max=max, min=min, sign=lambda v: math.copysign(1.0, v) if v else 0.0,
                         sin=math.sin, atan=math.atan, exp=math.exp, tanh=math.tanh, fabs=abs,
                         sqrt=math.sqrt, if_else=lambda c, a, b: a if c else b)
CASADI = SimpleNamespace(max=ca.fmax, min=ca.fmin, sign=ca.sign, sin=ca.sin, atan=ca.atan,
                         exp=ca.exp, tanh=ca.tanh, fabs=ca.fabs, sqrt=ca.sqrt,
                         if_else=ca.if_else)
