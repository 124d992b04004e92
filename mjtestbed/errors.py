"""The exception hierarchy: one base class and a few meaningful subclasses."""


class TestbedError(Exception):
    """Base class of every error mjtestbed raises on purpose."""

    __test__ = False  # not a pytest test class, despite the name
    exit_code = 2  # the command's exit status (mjtestbed.resources.EXIT_CODES)


class ConfigError(TestbedError):
    """A configuration value (TOML, CLI flag or argument) breaks a rule."""


class TerrainError(TestbedError):
    """A heightmap, DEM or terrain analysis request is invalid."""


class SamplingError(TerrainError):
    """No admissible point exists for a sampling request."""


class PhysicsError(TestbedError):
    """A physics scene, spawn or vehicle command is invalid."""


class IcdError(TestbedError):
    """A wire message breaks the Interface Control Document."""


class ResourceError(TestbedError):
    """The machine refused a resource: disk space, file descriptors, a port, a writable folder.

    Attributes:
        exit_code: the command's exit status for this fault (see :mod:`mjtestbed.resources`).
    """

    def __init__(self, message: str, exit_code: int) -> None:
        super().__init__(message)
        self.exit_code = exit_code


class WorkerError(TestbedError):
    """A worker process of a sweep died (killed, or crashed) before its episode finished."""

    exit_code = 70  # EX_SOFTWARE (mjtestbed.resources.EXIT_WORKER_DIED)
