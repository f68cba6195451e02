"""flexcert — stability certificates, tuning and simulation for decoupling-based
Cartesian impedance control of flexible-joint robots.

The toolkit is one namespace with four packages, imported one way
(``sim ← tuning ← verify ← reports``):

- :mod:`flexcert.sim` — the flexible-joint plant, both torque controllers, the simulator;
- :mod:`flexcert.tuning` — gains from bandwidth/damping specs, the singular-perturbation limit;
- :mod:`flexcert.verify` — the stability certificate, re-checked outside the solver;
- :mod:`flexcert.reports` — config files, the ``flexcert`` command line, JSON, HTML and PDF.

The most used names are re-exported here and imported on first use, so
``import flexcert`` stays fast (numpy, cvxpy and Pinocchio load only when needed).
The maths and conventions are in ``docs/theory.md``.
"""

from __future__ import annotations

import importlib

from ._version import __version__

#: public name -> the package that defines it
_EXPORTS = {
    "certify": "flexcert.verify", "Certificate": "flexcert.verify", "Region": "flexcert.verify", "Box": "flexcert.verify",
    "design": "flexcert.verify", "DesignResult": "flexcert.verify",
    "tune": "flexcert.tuning", "sp_stability_limit": "flexcert.tuning",
    "simulate": "flexcert.sim", "SimResult": "flexcert.sim", "Scenario": "flexcert.sim", "GainSet": "flexcert.sim",
    "SingleJoint": "flexcert.sim", "PlanarChain": "flexcert.sim", "UrdfRobot": "flexcert.sim",
    "planar_2r": "flexcert.sim", "planar_3r": "flexcert.sim", "RobotModel": "flexcert.sim",
    "FlexcertError": "flexcert.sim", "InputError": "flexcert.sim",
    "FlexiblePlant": "flexcert.sim", "Decoupling": "flexcert.sim", "SingularPerturbation": "flexcert.sim",
    "Timing": "flexcert.sim",
}

__all__ = ["__version__", *_EXPORTS]


#: the packages, imported on first use as attributes (``import flexcert; flexcert.sim``) as well as by name
_PACKAGES = ("sim", "tuning", "verify", "reports")


def __getattr__(name: str):
    if name in _PACKAGES:
        return importlib.import_module(f"flexcert.{name}")       # the import binds it here
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'flexcert' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS) | set(_PACKAGES))
