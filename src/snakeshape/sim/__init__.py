"""MuJoCo digital twin: model generation, terrains, scenarios and the closed loop.

Needs the ``sim`` extra (``pip install snakeshape[sim]``).
"""
