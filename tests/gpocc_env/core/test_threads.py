"""torch_threads sets torch's pool for a block and gives the caller's count back, also on an error."""

from __future__ import annotations

import pytest
import torch

from gpocc_env.core.threads import torch_threads


def test_torch_threads_hold_for_the_block_and_come_back():
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        with torch_threads(1):
            assert torch.get_num_threads() == 1
        assert torch.get_num_threads() == 2
        with pytest.raises(RuntimeError, match="inside"), torch_threads(1):
            raise RuntimeError("inside")
        assert torch.get_num_threads() == 2
        with torch_threads(None):  # None leaves the count as it is
            assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)
