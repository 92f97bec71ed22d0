"""Exceptions of the public API.

Every user mistake raises a subclass of :class:`ValueError` whose message names
the offending input, its value and what would have been valid. Physical
outcomes of a simulation (roll-over, Zeno, no touchdown) are *not* exceptions:
they are reported through a status on the result object, and so are the work
bounds (a simulation's evaluation budget or wall time, IPOPT's wall time).
"""


class EdubotOptError(ValueError):
    """Base class of all input errors raised by edubot_opt."""


class ParameterError(EdubotOptError):
    """A model parameter is unknown, missing, not a finite real number, outside its valid
    range, or the parameter set makes a declared time scale of the model too fast."""


class ModelError(EdubotOptError):
    """A hybrid-system description is inconsistent (unknown mode, bad shape, ...)."""


class StateError(EdubotOptError):
    """A state is malformed (shape, complex, not finite) or not admissible for the requested
    use (past a terminal condition such as a roll-over, no crossing of the section)."""


class OptionError(EdubotOptError):
    """An options dataclass, or a function's count, step or other numeric argument,
    received a value outside its valid range."""


class NoReturnError(EdubotOptError):
    """A return map was evaluated at a state whose trajectory does not return to the section."""


class PersistenceError(EdubotOptError):
    """A saved file is unreadable, of another schema or version, damaged, or incomplete."""


class GaitError(EdubotOptError):
    """A named gait is unknown, or its event sequence contradicts its definition."""


class GaitNotFoundError(GaitError):
    """A named gait search produced no BVP solution at all (the message lists the attempts)."""
