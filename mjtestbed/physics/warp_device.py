"""Warp devices for the batch backend: ``cpu`` or ``cuda``, chosen once, checked before use."""

from __future__ import annotations

import contextlib
import logging
import os
import sys
import tempfile
from collections.abc import Iterator

from mjtestbed.errors import ConfigError

log = logging.getLogger(__name__)

DEVICE_ENV = "MJTESTBED_DEVICE"
"""Environment variable holding the device ``--device`` chose (worker processes inherit it)."""
DEVICES = ("cpu", "cuda")
"""Device names the batch backend accepts (``cuda`` may carry an index: ``cuda:1``)."""


def import_warp():
    """``(warp, mujoco_warp)``, imported quietly.

    Raises:
        ConfigError: the ``gpu`` extra is not installed.
    """
    try:
        import warp as wp

        wp.config.log_level = wp.LOG_ERROR  # before Warp initialises: no banner, no load lines
        if os.environ.get("MJTESTBED_WARP_CACHE"):
            # A kernel cache of its own (the cold-cache measurement of the tests sets it).
            wp.config.kernel_cache_dir = os.environ["MJTESTBED_WARP_CACHE"]
        with _without_cuda_driver_warning():
            import mujoco_warp as mjw

            wp.init()
    except ImportError as exc:  # pragma: no cover - the gpu extra is part of make test
        raise ConfigError(
            f"backend='warp' needs the gpu extra (pip install '.[gpu]'): {exc}"
        ) from None
    return wp, mjw


_NO_DRIVER = b"Could not find or load the NVIDIA CUDA driver"


@contextlib.contextmanager
def _without_cuda_driver_warning() -> Iterator[None]:
    """Warp's native library prints a CUDA-driver warning on every machine without a GPU; the
    device choice says that in one line of its own (:func:`resolve_device`). Everything else
    written to stderr meanwhile is passed on."""
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError):  # no usable stderr: nothing to filter
        yield
        return
    with tempfile.TemporaryFile() as captured:
        os.dup2(captured.fileno(), 2)
        try:
            yield
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            captured.seek(0)
            kept = [ln for ln in captured.read().splitlines(keepends=True) if _NO_DRIVER not in ln]
            if kept:
                sys.stderr.write(b"".join(kept).decode("utf-8", errors="replace"))
                sys.stderr.flush()


def resolve_device(name: str | None = None, *, note: bool = True) -> str:
    """The Warp device to run on.

    Args:
        name: ``cpu``, ``cuda`` or ``cuda:N``; None takes ``$MJTESTBED_DEVICE``, else ``cuda``
            when a CUDA device is present, else ``cpu`` (with a one-line note on stderr when
            ``note``).

    Raises:
        ConfigError: an unknown name, or ``cuda`` on a machine without a CUDA device.
    """
    wp, _ = import_warp()
    name = name or os.environ.get(DEVICE_ENV) or None
    if name is None:
        if wp.is_cuda_available():
            return "cuda"
        if note:
            print("note: no CUDA device found; MuJoCo Warp runs on the cpu device", file=sys.stderr)
        return "cpu"
    dev = str(name).strip().lower()
    base, _, index = dev.partition(":")
    if base not in DEVICES or (index and (base != "cuda" or not index.isdigit())):
        raise ConfigError(f"device={name!r} is unknown; choose cpu or cuda (cuda:N for GPU N)")
    if base == "cuda":
        count = wp.get_cuda_device_count() if wp.is_cuda_available() else 0
        if count == 0:
            raise ConfigError(f"device={name!r} asks for CUDA but this machine has no CUDA device")
        if index and int(index) >= count:
            raise ConfigError(f"device={name!r}: this machine has {count} CUDA device(s)")
    return dev


def free_memory_bytes(device: str) -> int:
    """Memory the device can still give, bytes (host RAM available for ``cpu``)."""
    wp, _ = import_warp()
    if device.startswith("cuda"):
        return int(wp.get_device(device).free_memory)
    import psutil

    return int(psutil.virtual_memory().available)


def select_device(name: str | None) -> None:
    """Check ``--device`` now (a bad name fails before any work) and pass it on through
    ``$MJTESTBED_DEVICE`` to every backend this process and its workers build."""
    if name is None:
        return
    os.environ[DEVICE_ENV] = resolve_device(name)
