"""mjtestbed: a MuJoCo physics testbed for autonomous ground vehicles and logistics planners."""

__version__ = "0.1.0"
