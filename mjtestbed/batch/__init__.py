"""Batch physics on MuJoCo Warp: many supply runs stepped at once (the ``gpu`` extra).

- :mod:`mjtestbed.batch.device`: the Warp device (``cpu`` / ``cuda``) and its memory;
- :mod:`mjtestbed.batch.physics`: :class:`~mjtestbed.batch.physics.WarpWorld`, ``nworld``
  tracked vehicles, one per world, each world on its own map, telemetry as arrays.

This package is physics: it sits below the kernel (``tests/test_layers.py``). What drives it
lives on the layers that own those roles: ``WarpBackend``, the ``warp`` backend of the serial
kernel, in :mod:`mjtestbed.kernel.warp_backend`; ``BatchKernel``, the supply-run tick for all
worlds at once, in :mod:`mjtestbed.kernel.batch`; experiment tasks run as batches in
:mod:`mjtestbed.experiments.batch`.
"""
