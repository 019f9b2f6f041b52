"""Fixtures shared by the solver tests."""
import pytest

from tests.helpers import random_instance


@pytest.fixture(scope="module")
def flexible_1t6s():
    """One truck, six deliveries in free order, back to the depot; the generator's CCCV chargers."""
    return random_instance(3, 1, 6, "flexible", noise=False)
