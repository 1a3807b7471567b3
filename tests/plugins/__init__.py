"""Example extensions used by tests/test_extensions.py: each is one module with one registration."""
