"""Command-line acceptance options shared by the tests.

The small solves of the tests (a few nodes) are far from verify's defaults (1 mm, 10 mrad, 10 µm
into the surface); a test that needs such a solve written as an accepted ``<name>`` passes
:data:`LOOSE`.  The tests of the acceptance itself use the defaults.
"""

#: 10 m, 10 rad and 10 m into the surface: only an integrator failure or a damaged file fails.
LOOSE = ["--tolerance", "10", "--joint-tolerance", "10", "--surface-tolerance", "10"]
