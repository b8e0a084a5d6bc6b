"""Objects to grasp: shapes with surface maps, normals, distances and mass.

:mod:`~graspopt.objects.shapes` is plain numpy (the model layer uses it);
:mod:`~graspopt.objects.symbolic` holds the CasADi surface maps the optimisers build on.
"""

from .shapes import SHAPES, SIZE_FIELDS, Box, Cylinder, Ellipsoid, Shape, SmoothShape, Sphere, Superquadric, make_shape

__all__ = [
    "SHAPES",
    "SIZE_FIELDS",
    "Box",
    "Cylinder",
    "Ellipsoid",
    "Shape",
    "SmoothShape",
    "Sphere",
    "Superquadric",
    "make_shape",
]
