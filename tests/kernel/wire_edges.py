"""Float values at the wire's edges: the mutation tests of the manifest's columns and block draw
from them (NaN, infinities, signed zeros, subnormals, each bound and its neighbours)."""

FLOAT_EDGES = [
    float("nan"),
    float("inf"),
    -float("inf"),
    -0.0,
    0.0,
    -1e-300,
    5e-324,
    1.0,
    89.99999999999999,
    90.0,
    90.00000000000001,
    100.0,
    100.00000000000001,
    359.99999999999994,
    360.0,
    -1.0,
    1e308,
    -1e308,
    1e6,
    2.0,
    2.0000000000000004,
    -2.0000000000000004,
    1e200,
]
