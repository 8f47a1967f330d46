import pytest

from swim.planning.cem import torch_threads


@pytest.fixture(scope="module")
def one_torch_thread():
    """Tiny models: a second intra-op thread only adds synchronisation (very slow on a loaded machine)."""
    with torch_threads(1):
        yield
