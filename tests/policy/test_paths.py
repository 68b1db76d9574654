"""Unit tests of the four Stage-2 paths, each against a hand-derived expectation."""

from __future__ import annotations

import torch
from torch import nn

from lerobot_decowam.paths import (
    EgoMotionToken,
    FutureBottleneck,
    GradientReversal,
    ResidualAdapter,
    geometry_loss,
    latent_summary,
    pooled_context,
)


def test_untrained_adapter_is_exact_identity():
    adapter = ResidualAdapter(hidden_dim=32, bottleneck_dim=8)
    h = torch.randn(2, 5, 32)
    assert torch.equal(adapter(h), h)


def test_adapter_follows_the_paper_formula_once_trained():
    adapter = ResidualAdapter(hidden_dim=6, bottleneck_dim=3)
    nn.init.normal_(adapter.up.weight)
    with torch.no_grad():
        adapter.alpha.fill_(0.5)
    h = torch.randn(4, 6)
    expected = h + 0.5 * adapter.up(
        nn.functional.silu(adapter.down(nn.functional.layer_norm(h, (6,), adapter.norm.weight, adapter.norm.bias)))
    )
    torch.testing.assert_close(adapter(h), expected)


def test_gradient_reversal_flips_the_sign_and_scales():
    x = torch.randn(3, 4, requires_grad=True)
    weights = torch.randn(3, 4)
    (GradientReversal.apply(x, 2.0) * weights).sum().backward()
    torch.testing.assert_close(x.grad, -2.0 * weights)
    y = x.detach().clone().requires_grad_(True)
    assert torch.equal(GradientReversal.apply(y, 1.0), y)


def test_geometry_loss_on_a_hand_computed_example():
    # Three latents on a line at 0, 1, 3 and actions at 0, 2, 4 (flattened 1-D chunks).
    z = torch.tensor([[0.0], [1.0], [3.0]])
    actions = torch.tensor([[[0.0]], [[2.0]], [[4.0]]])
    # Off-diagonal distances: z {1, 3, 2} (each twice), median 2; actions {2, 4, 2}, median 2.
    d_z = torch.tensor([1.0, 3.0, 1.0, 2.0, 3.0, 2.0]) / 2.0
    d_a = torch.tensor([2.0, 4.0, 2.0, 2.0, 4.0, 2.0]) / 2.0
    diff = (d_z - d_a).abs()
    expected = torch.where(diff < 1.0, 0.5 * diff**2, diff - 0.5).mean()
    torch.testing.assert_close(geometry_loss(z, actions), expected)
    # Same geometry up to scale costs nothing: the batch medians absorb the scale.
    torch.testing.assert_close(geometry_loss(z * 7.0, actions * 5.0), geometry_loss(z, actions))
    assert geometry_loss(torch.tensor([[0.0], [2.0], [4.0]]), actions).item() == 0.0


def test_geometry_loss_has_finite_gradients_with_duplicate_latents():
    z = torch.tensor([[1.0, 1.0], [1.0, 1.0], [0.0, 2.0]], requires_grad=True)
    geometry_loss(z, torch.randn(3, 4, 2)).backward()
    assert torch.isfinite(z.grad).all()


def test_latent_summary_is_channel_mean_and_std():
    latents = torch.randn(2, 48, 3, 4, 5)
    summary = latent_summary(latents)
    assert summary.shape == (2, 96)
    torch.testing.assert_close(summary[:, :48], latents.mean(dim=(2, 3, 4)))
    torch.testing.assert_close(summary[:, 48:], latents.std(dim=(2, 3, 4), unbiased=False))


def test_pooled_context_ignores_masked_tokens():
    context = torch.tensor([[[1.0, 2.0], [3.0, 4.0], [100.0, 100.0]]])
    mask = torch.tensor([[True, True, False]])
    torch.testing.assert_close(pooled_context(context, mask), torch.tensor([[2.0, 3.0]]))


def test_ego_motion_reads_only_the_base_channels():
    ego = EgoMotionToken(hidden_dim=8, base_indices=[7, 8, 9], scale=2.0)
    nn.init.normal_(ego.proj.weight)
    state = torch.randn(2, 14)
    other = state.clone()
    other[:, :7] += 5.0
    other[:, 10:] -= 3.0
    assert ego(state).shape == (2, 1, 8)
    assert torch.equal(ego(state), ego(other))
    torch.testing.assert_close(ego(state), 2.0 * ego.proj(state[:, 7:10]).unsqueeze(1))


def _small_bottleneck(**loss_weights: float) -> FutureBottleneck:
    return FutureBottleneck(
        latent_channels=4, state_dim=3, action_horizon=2, action_dim=2, context_dim=5, latent_dim=6,
        hidden_dim=8, context_scale=1.0, **loss_weights,
    )  # fmt: skip


def test_distillation_trains_the_student_but_not_the_teacher():
    bottleneck = _small_bottleneck(lambda_act=0.0, lambda_dist=1.0, lambda_geom=0.0)
    current, future, state = torch.randn(4, 8), torch.randn(4, 8), torch.randn(4, 3)
    z_student = bottleneck.student_latent(current, state)
    loss, metrics = bottleneck.loss(z_student, current, future, state, torch.randn(4, 2, 2), None)
    assert set(metrics) == {"q_rec_student", "q_rec_teacher", "q_distill", "q_geom"}
    loss.backward()
    assert all(p.grad is None or not p.grad.any() for p in bottleneck.teacher.parameters())
    assert any(p.grad is not None and p.grad.any() for p in bottleneck.student.parameters())


def test_student_latent_is_a_function_of_present_inputs_only():
    bottleneck = _small_bottleneck(lambda_act=1.0, lambda_dist=1.0, lambda_geom=1.0)
    assert bottleneck.student[0].in_features == 8 + 3
    assert bottleneck.teacher[0].in_features == 8 + 8 + 3
