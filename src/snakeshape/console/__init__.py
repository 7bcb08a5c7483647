"""The operator console in the browser: drive the twin, choose the deforming part and
the shape target point, preview, execute (``snakeshape console``; needs viser).

:mod:`~snakeshape.console.driver` (the loop's driver, no browser),
:mod:`~snakeshape.console.recovery` (preview, suggest, execute checks),
:mod:`~snakeshape.console.session` (the twin's thread, log and metrics),
:mod:`~snakeshape.console.scene` and :mod:`~snakeshape.console.app` (the page),
:mod:`~snakeshape.console.replay` (``--replay DIR``).
"""
