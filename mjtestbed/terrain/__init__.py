"""Terrain intelligence: heightmaps, DEMs, fractal noise, slope classes, rejection-free sampling."""

from mjtestbed.terrain.heightmap import Heightmap

__all__ = ["Heightmap"]
