"""rcvsim.util.collector.long_lived: the collector paused within, what was made frozen after, and
the collector as it was in every case."""

from __future__ import annotations

import gc

import pytest

from rcvsim.util.collector import long_lived


@pytest.fixture
def frozen_restored():
    enabled = gc.isenabled()
    yield
    gc.unfreeze()     # this test's freezes only (the suite freezes nothing it relies on)
    if enabled:
        gc.enable()


def test_paused_within_then_frozen_and_running_again(frozen_restored):
    gc.enable()
    before = gc.get_freeze_count()
    with long_lived():
        assert not gc.isenabled()
        made = [[i] for i in range(1000)]
    assert gc.isenabled() and gc.get_freeze_count() >= before + len(made)


def test_a_raising_block_freezes_nothing_and_restores_the_collector(frozen_restored):
    gc.enable()
    before = gc.get_freeze_count()
    with pytest.raises(ValueError), long_lived():
        raise ValueError("start-up failed")
    assert gc.isenabled() and gc.get_freeze_count() == before


def test_a_paused_collector_stays_paused(frozen_restored):
    gc.disable()
    with long_lived():
        pass
    assert not gc.isenabled()
