import os

import pytest

os.environ.setdefault("WARP_CACHE_PATH", os.path.join(os.path.dirname(__file__), "..", ".warp_cache"))


def _devices():
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    wp.init()
    return ["cpu"] + (["cuda:0"] if wp.is_cuda_available() else [])


DEVICES = _devices()


@pytest.fixture(params=DEVICES)
def device(request):
    return request.param


@pytest.fixture(scope="session")
def shadow():
    from dgn_warp.hands import load_hand

    return load_hand("shadow")
