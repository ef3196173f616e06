"""Test setup: thread settings for a 2-core box, model_export on sys.path, shared tiny fixtures.

Only the ``tiny`` config is ever built or exported here (pi05 / pi05-small are checked
analytically). Session fixtures export each bundle once into a temporary directory.
"""

import os
import sys

os.environ["OPENBLAS_NUM_THREADS"] = "2"
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import pytest  # noqa: E402
import torch  # noqa: E402

torch.set_num_threads(1)

from seam_export.config import CONFIGS  # noqa: E402
from seam_export.export import export_bundle  # noqa: E402
from seam_export.pi05 import build_policy  # noqa: E402

TINY = CONFIGS["tiny"]
SEED = 7


def _quiet(_msg: str) -> None:
    pass


@pytest.fixture(scope="session")
def tiny_cfg():
    return TINY


@pytest.fixture(scope="session")
def tiny_policy():
    return build_policy(TINY, SEED)


@pytest.fixture(scope="session")
def tiny_inputs():
    """B = 3 observations with a missing camera and text padding, plus x_t and t."""
    g = torch.Generator().manual_seed(99)
    b, c, s, t = 3, TINY.num_cameras, TINY.vision.image_size, TINY.max_tokens
    images = torch.rand(b, c, 3, s, s, generator=g) * 2 - 1
    image_mask = torch.ones(b, c, dtype=torch.bool)
    image_mask[1, 2] = False
    tokens = torch.randint(1, TINY.lm.vocab_size, (b, t), generator=g)
    token_mask = torch.ones(b, t, dtype=torch.bool)
    token_mask[0, 12:] = False
    token_mask[2, 4:] = False
    x_t = torch.randn(b, TINY.horizon, TINY.action_dim, generator=g)
    time = torch.tensor([1.0, 0.55, 0.1])
    return {
        "images": images,
        "image_mask": image_mask,
        "tokens": tokens,
        "token_mask": token_mask,
        "x_t": x_t,
        "t": time,
    }


@pytest.fixture(scope="session")
def bundle_factory(tmp_path_factory):
    """export(parts=..., fault=..., seed=...) -> bundle dir, cached per argument tuple."""
    cache = {}

    def make(parts="all", fault="none", seed=SEED):
        key = (parts, fault, seed)
        if key not in cache:
            out = tmp_path_factory.mktemp(f"bundle_{parts}_{fault}_{seed}")
            export_bundle("tiny", seed, str(out), parts=parts, fault=fault, log=_quiet)
            cache[key] = str(out)
        return cache[key]

    return make


@pytest.fixture(scope="session")
def tiny_bundle(bundle_factory):
    return bundle_factory()
