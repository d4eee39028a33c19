"""Named random streams: the same path gives the same draws, another path differs."""

from darlei.seeding import derive_seed, rng


def test_streams_are_reproducible_and_independent():
    a = rng(7, "candidate", 3).random(5)
    assert (a == rng(7, "candidate", 3).random(5)).all()
    assert not (a == rng(7, "candidate", 4).random(5)).all()
    assert not (a == rng(8, "candidate", 3).random(5)).all()
    assert derive_seed(1, "ppo") == derive_seed(1, "ppo") != derive_seed(1, "task")
    assert 0 <= derive_seed(1, "ppo") < 2**63
