"""Exception types. Every user-facing failure is one of these, carrying one clear message."""


class Frontier4DError(Exception):
    """Base class for errors the CLI reports as a single line (no traceback)."""


class MapError(Frontier4DError):
    """A map file or map specification is missing, malformed or unusable (names file and problem)."""


class ConfigError(Frontier4DError):
    """An invalid configuration value or command-line argument."""


class PoseError(Frontier4DError):
    """A start pose that is outside the map or inside an obstacle (for the robot's disc)."""


class CheckpointError(Frontier4DError):
    """A checkpoint file that is missing, unreadable, or of the wrong architecture."""


class ActionError(Frontier4DError):
    """An action that is not a valid frontier index for the current observation."""


class Frontier4DWarning(UserWarning):
    """Something the user should know that does not stop the command (e.g. damaged lines skipped in a
    results file); the CLI prints it as one ``frontier4d: warning: ...`` line."""
