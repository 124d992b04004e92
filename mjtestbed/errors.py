"""The exception hierarchy: one base class and a few meaningful subclasses."""


class TestbedError(Exception):
    """Base class of every error mjtestbed raises on purpose."""

    __test__ = False  # not a pytest test class, despite the name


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
