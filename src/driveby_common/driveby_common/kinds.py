"""
String-valued enumerations that read as their value, on every supported Python.

States and kinds (a passage's status, a node's state, a warning's kind) are enums whose
members compare equal to, print as and serialise as their plain string value, so a JSON
result or a log line holds ``'complete'``, not ``'Status.COMPLETE'``. ``enum.StrEnum`` does
this from Python 3.11; the project supports 3.10 too, hence this one small base class.
"""
import enum


class StrEnum(str, enum.Enum):
    """An Enum of strings whose ``str()`` and ``format()`` are the member's value."""

    def __str__(self) -> str:
        return str(self.value)

    def __format__(self, spec: str) -> str:
        return format(str(self.value), spec)
