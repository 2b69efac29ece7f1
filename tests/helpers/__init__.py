"""Helpers shared by the tests: synthetic scenes, rendered clips, truth checks.

Imported as ``tests.helpers.<module>`` (``pythonpath = ["."]`` in ``pyproject.toml`` puts the
repository root first on the path; ``tests/__init__.py`` makes ``tests`` a regular package, so
no installed package called ``tests`` can shadow it). Never ``from conftest import``.
"""
