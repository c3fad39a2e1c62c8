"""The ``drake-crane`` sub-commands, one module each (``plan``, ``simulate``, ``view``,
``identify``, ``excite``, ``study``, ``run``, ``export``, ``scenarios``): a ``run_*(args) -> int`` handler that checks
the options, calls the Python API of the layer that does the work and prints the result.
``cli.py`` names them; nothing below this layer imports them (the import-linter contract in
pyproject.toml).
"""
