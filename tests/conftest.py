import pytest


@pytest.fixture(scope="session", autouse=True)
def _compiled_kernels():
    """Load the compiled kernels once, before any test patches the classes a warm-up
    runs, and so that worker processes started by tests find a complete cache."""
    import cellshape

    cellshape.warm_up()
