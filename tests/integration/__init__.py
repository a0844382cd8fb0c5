"""The node's integration tests over real DDS (a package, so that its conftest.py and
tests/conftest.py do not clash as modules named conftest)."""
