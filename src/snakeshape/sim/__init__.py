"""MuJoCo digital twin: model generation, terrains, scenarios and the closed loop.

Needs the ``sim`` extra (``pip install snakeshape[sim]``). Importing this package
chooses MuJoCo's offscreen OpenGL backend (``MUJOCO_GL``: EGL, else OSMesa, unless
already set) before any module here imports MuJoCo; see :mod:`snakeshape.sim.gl`.
"""

from snakeshape.sim.gl import configure as _configure_gl

_configure_gl()
