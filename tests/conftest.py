import pytest

from teleadapt.scenarios.catalog import builtin_path
from teleadapt.scenarios.schema import load_scenario


@pytest.fixture(scope="session")
def free_motion():
    return load_scenario(builtin_path("free_motion"))


@pytest.fixture(scope="session")
def contact_motion():
    return load_scenario(builtin_path("contact_motion"))
