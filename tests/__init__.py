"""The test suite; shared helpers live in :mod:`tests.helpers` (test folders mirror ``src/``)."""
