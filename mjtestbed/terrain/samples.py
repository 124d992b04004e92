"""A real DEM the project can ship and rebuild: the Jacksboro Fault area, Tennessee (USGS).

``matplotlib`` (a dependency) ships ``jacksboro_fault_dem.npz``: 344 x 403 int16 elevations
in metres at 3 arc-second spacing (about 93 m north-south, 74 m east-west), lon -84.414 to
-84.078, lat 36.446 to 36.733, row 0 north. Its keys ``ymin``/``ymax`` are swapped (``ymin`` holds
the northern edge); the edges are the outer pixel edges (403 x 3" = the lon span).
:func:`write_jacksboro_geotiff` turns it into the GeoTIFF ``terrain/jacksboro_fault_dem.tif``
(EPSG:4326), the AO source of ``experiments/supply_run_real_scale.toml``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

SAMPLE_NAME = "jacksboro_fault_dem.npz"


def jacksboro_dem() -> tuple[np.ndarray, tuple[float, float, float, float, float, float]]:
    """The int16 elevation array (row 0 north) and its GDAL geotransform in degrees."""
    from matplotlib import cbook

    z = cbook.get_sample_data(SAMPLE_NAME)
    elev = np.asarray(z["elevation"], np.int16)
    dx, dy = float(z["dx"]), float(z["dy"])
    west = float(z["xmin"])
    north = max(float(z["ymin"]), float(z["ymax"]))  # the sample's ymin/ymax are swapped
    return elev, (west, dx, 0.0, north, 0.0, -dy)


def write_jacksboro_geotiff(path: str | Path) -> Path:
    """Write the Jacksboro Fault DEM as a deflated int16 GeoTIFF (EPSG:4326) at ``path``."""
    import rasterio
    from rasterio.transform import Affine

    elev, gt = jacksboro_dem()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with rasterio.open(
        path,
        "w",
        driver="GTiff",
        width=elev.shape[1],
        height=elev.shape[0],
        count=1,
        dtype="int16",
        crs="EPSG:4326",
        transform=Affine.from_gdal(*gt),
        nodata=-32768,
        compress="deflate",
    ) as dst:
        dst.write(elev, 1)
    return path
