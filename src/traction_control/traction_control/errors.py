"""Exception classes of the traction-control stack.

Every error names what was wrong and what was expected, e.g.
``vehicle.yaml: body.mass_kg=-3 outside [100, 5000]``.
"""


class TractionError(Exception):
    """Base class of every error this package raises on purpose."""


class ConfigError(TractionError):
    """A configuration file or value is missing, malformed or out of range."""


class ScenarioError(ConfigError):
    """A scenario file is malformed or names an impossible experiment."""


class FrictionMapError(TractionError):
    """A friction map is malformed (segment order, mu range, finite values)."""


class SolverError(TractionError):
    """The optimal control problem could not be built or solved."""


class BagError(TractionError):
    """A bag is missing, unreadable, cut short beyond use, or lacks what was asked of it."""


class TimelineError(TractionError):
    """A node timeline (``timeline_dir``) is missing, malformed or has no steps to show."""
