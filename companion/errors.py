"""The package's exception tree.

One root so callers can catch everything the project raises on purpose::

    GuidanceError
    ├── ConfigError          bad field config, scenario or argument (CLI exit code 2)
    ├── LinkError            a MAVLink link could not be opened or failed
    │   └── DialectError     the private dialect could not be generated or loaded
    ├── EstimationError      the target filter was asked something it cannot answer
    └── PlanningError        the optimiser failed in a way a policy cannot absorb
"""

from __future__ import annotations


class GuidanceError(Exception):
    """Root of every exception this project raises deliberately."""


class ConfigError(GuidanceError):
    """Invalid configuration or scenario input.

    ``str()`` is one line naming the file and the key, ready for the terminal.
    """

    def __init__(self, message: str, *, source: str | None = None, key: str | None = None):
        self.source = source
        self.key = key
        where = ""
        if source:
            where = f"{source}: "
        if key:
            where += f"{key}: "
        super().__init__(f"{where}{message}")


class LinkError(GuidanceError):
    """A MAVLink link could not be opened, or failed while in use."""


class DialectError(LinkError):
    """The private ``guidance.xml`` dialect could not be generated or imported."""


class EstimationError(GuidanceError):
    """The target belief cannot answer (e.g. asked for an estimate before any measurement)."""


class PlanningError(GuidanceError):
    """The guidance optimiser failed in a way no policy fallback can absorb."""
