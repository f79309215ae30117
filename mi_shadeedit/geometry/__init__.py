"""Geometry layer: surfaces with a (u, v) parameterisation, and the vertex map over (u, v)."""

from .surface import Sphere, Surface
from .vertexmap import VertexMap

__all__ = ["Surface", "Sphere", "VertexMap"]
