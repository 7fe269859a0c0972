"""Shared fixtures. Diagrams are costly to build and Python LeafSystems are
not garbage-collected in Drake 1.51 (see ARCHITECTURE.md), so models and
simulations that several tests look at are built once per session."""

import pytest

from bruce_drake.models.description import make_bruce_plant


@pytest.fixture(scope="session")
def paper_model():
    return make_bruce_plant("paper")


@pytest.fixture(scope="session")
def op_model():
    return make_bruce_plant("bruce_op")


@pytest.fixture(scope="session")
def meshcat():
    from pydrake.geometry import Meshcat

    return Meshcat()
