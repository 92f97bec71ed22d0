"""Exceptions of the public API.

Every user mistake raises a subclass of :class:`ValueError` whose message names
the offending input, its value and what would have been valid. Physical
outcomes of a simulation (roll-over, Zeno, no touchdown) are *not* exceptions:
they are reported through a status on the result object.
"""


class EdubotOptError(ValueError):
    """Base class of all input errors raised by edubot_opt."""


class ParameterError(EdubotOptError):
    """A model parameter is unknown, not finite or outside its valid range."""


class ModelError(EdubotOptError):
    """A hybrid-system description is inconsistent (unknown mode, bad shape, ...)."""


class StateError(EdubotOptError):
    """An initial state is malformed or not admissible for the requested use."""


class OptionError(EdubotOptError):
    """An options dataclass received a value outside its valid range."""


class NoReturnError(EdubotOptError):
    """A return map was evaluated at a state whose trajectory does not return to the section."""


class PersistenceError(EdubotOptError):
    """A saved file is unreadable, of another schema or version, damaged, or incomplete."""


class GaitError(EdubotOptError):
    """A named gait is unknown, or its event sequence contradicts its definition."""


class GaitNotFoundError(GaitError):
    """A named gait search produced no BVP solution at all (the message lists the attempts)."""
