"""Exceptions of rover_dyn. Every error derives from :class:`RoverDynError`."""


class RoverDynError(Exception):
    """Base class of every error raised by rover_dyn."""


class ParameterError(RoverDynError, ValueError):
    """A parameter is outside its valid range.

    The message names the field, the value and the valid range.
    """

    def __init__(self, field: str, value, valid: str, context: str = ""):
        self.field = field
        self.value = value
        self.valid = valid
        where = f"{context}: " if context else ""
        super().__init__(f"{where}{field} = {value!r} is invalid; valid range: {valid}")


class UnknownNameError(RoverDynError, KeyError):
    """A name (soil preset, effect, joint...) is not known; the message lists the valid ones."""

    def __init__(self, kind: str, name: str, valid):
        self.kind = kind
        self.name = name
        self.valid = sorted(valid)
        super().__init__(f"unknown {kind} {name!r}; valid: {', '.join(self.valid)}")

    def __str__(self) -> str:  # KeyError would repr() the message
        return self.args[0]


class DivergenceError(RoverDynError, RuntimeError):
    """A simulation diverged (state not finite or physically impossible)."""


class DataError(RoverDynError, ValueError):
    """Input data is malformed; the message names the column and row."""
