"""Batch physics on MuJoCo Warp: many supply runs stepped at once (the ``gpu`` extra).

- :mod:`mjtestbed.batch.device`: the Warp device (``cpu`` / ``cuda``) and its memory;
- :mod:`mjtestbed.batch.physics`: :class:`~mjtestbed.batch.physics.WarpWorld`, ``nworld``
  tracked vehicles, one per world, each world on its own map, telemetry as arrays;
- :mod:`mjtestbed.batch.backend`: ``WarpBackend``, the ``warp`` physics backend of the serial
  kernel (one episode, one world);
- :mod:`mjtestbed.batch.kernel`: ``BatchKernel``, the supply-run tick for all worlds at once
  (vectorised logistics, service trials, constraints, events and pure pursuit).
"""
