"""Running input and value normalization (rl_games' RunningMeanStd)."""

import torch

from darlei.rl.normalization import RunningNorm


def test_batched_updates_match_full_statistics():
    g = torch.Generator().manual_seed(0)
    data = torch.randn(1000, 3, generator=g) * torch.tensor([1.0, 5.0, 0.1]) + torch.tensor([2.0, -1.0, 0.0])
    norm = RunningNorm(3)
    for chunk in data.split(137):
        norm.update(chunk)
    torch.testing.assert_close(norm.mean.float(), data.mean(0), atol=1e-4, rtol=1e-4)
    torch.testing.assert_close(norm.var.float(), data.var(0, unbiased=False), atol=1e-3, rtol=1e-3)
    y = norm.normalize(data)
    torch.testing.assert_close(y.mean(0), torch.zeros(3), atol=1e-3, rtol=0)
    torch.testing.assert_close(y.std(0, unbiased=False), torch.ones(3), atol=1e-3, rtol=0)


def test_normalize_clamps_and_denormalize_inverts():
    norm = RunningNorm(2, clip=5.0)
    norm.update(torch.tensor([[0.0, 0.0], [2.0, 2.0]]))  # mean 1, var 1
    assert norm.normalize(torch.tensor([[100.0, -100.0]])).tolist() == [[5.0, -5.0]]
    x = torch.tensor([[1.5, -0.3]])
    torch.testing.assert_close(norm.denormalize(RunningNorm.normalize(norm, x)), x)
    # out-of-range inputs are clamped before denormalizing, as rl_games does for values
    torch.testing.assert_close(norm.denormalize(torch.tensor([[100.0, -100.0]])),
                               norm.denormalize(torch.tensor([[5.0, -5.0]])))
    unclipped = RunningNorm(1)
    unclipped.update(torch.tensor([[0.0], [2.0]]))
    assert unclipped.normalize(torch.tensor([[100.0]])).item() > 90


def test_statistics_are_state_dict_buffers():
    norm = RunningNorm(2)
    norm.update(torch.randn(10, 2))
    other = RunningNorm(2)
    other.load_state_dict(norm.state_dict())
    assert set(norm.state_dict()) == {"mean", "var", "count"}
    torch.testing.assert_close(other.mean, norm.mean)
    assert other.count.item() == norm.count.item()
