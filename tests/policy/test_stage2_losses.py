"""The Stage-2 objective: its weighting, what the path losses read, and each path switched off alone."""

from __future__ import annotations

import copy

import pytest
import torch

from lerobot_decowam.modeling_decowam import DecowamPolicy
from lerobot_decowam.paths import BaseArmFactorization

from .conftest import BATCH, perturb_paths, tiny_config, training_batch

PATHS = ("adapters", "future", "base_arm", "ego")
Q_TERMS = ("q_rec_student", "q_rec_teacher", "q_distill", "q_geom")
BA_TERMS = ("ba_base", "ba_arm", "ba_cross_base", "ba_cross_arm")
PATH_WEIGHTS = ("lambda_q", "gamma_q", "lambda_ba", "gamma_ba", "q_lambda_act", "q_lambda_dist", "q_lambda_geom")
UNIT_WEIGHTS = {"loss": {"lambda_video": 1.0, "lambda_action": 1.0}, **dict.fromkeys(PATH_WEIGHTS, 1.0)}


def _stage2(stage1_dir, **overrides) -> DecowamPolicy:
    return DecowamPolicy(tiny_config(stage=2, backbone_path=str(stage1_dir), **overrides))


def _forward(policy: DecowamPolicy, batch: dict, seed: int = 3) -> tuple[torch.Tensor, dict[str, float]]:
    """One training forward with the flow-matching noise and timesteps fixed by `seed`."""
    torch.manual_seed(seed)
    return policy.forward(batch)


def _weighted(raw: dict[str, float], w: dict) -> dict[str, float]:
    """The paper's L = l_v L_video + l_a L_action + g_q l_q L_q + g_ba l_ba L_disent, term by term."""
    loss_q = (
        w["q_lambda_act"] * (raw["q_rec_student"] + raw["q_rec_teacher"])
        + w["q_lambda_dist"] * raw["q_distill"]
        + w["q_lambda_geom"] * raw["q_geom"]
    )
    return {
        "loss_video": w["loss"]["lambda_video"] * raw["loss_video"],
        "loss_action": w["loss"]["lambda_action"] * raw["loss_action"],
        "loss_q": w["gamma_q"] * w["lambda_q"] * loss_q,
        "loss_disent": w["gamma_ba"] * w["lambda_ba"] * sum(raw[k] for k in BA_TERMS),
    }


def test_total_loss_is_the_weighted_sum_of_its_terms(stage1_dir):
    unit = perturb_paths(_stage2(stage1_dir, **UNIT_WEIGHTS))
    batch = training_batch()
    unit_loss, raw = _forward(unit, batch)
    assert raw["q_geom"] > 0 and raw["q_distill"] > 0  # every term takes part
    assert unit_loss.item() == pytest.approx(sum(raw[k] for k in ("loss_video", "loss_action", *Q_TERMS, *BA_TERMS)))
    # Distinct weights, so a weight applied to the wrong term shows; then one weight at a time.
    weights = {
        "loss": {"lambda_video": 0.7, "lambda_action": 1.9},
        "lambda_q": 0.3,
        "gamma_q": 0.6,
        "lambda_ba": 0.1,
        "gamma_ba": 3.0,
        "q_lambda_act": 0.5,
        "q_lambda_dist": 4.0,
        "q_lambda_geom": 2.5,
    }
    changes = (
        {},
        {"lambda_q": 0.9},
        {"gamma_ba": 0.5},
        {"q_lambda_geom": 0.0},
        {"loss": {**weights["loss"], "lambda_video": 0.2}},
    )
    for change in changes:
        w = {**weights, **change}
        policy = _stage2(stage1_dir, **w)
        policy.load_state_dict(unit.state_dict())
        loss, metrics = _forward(policy, batch)
        expected = _weighted(raw, w)
        for key, value in expected.items():
            assert metrics[key] == pytest.approx(value, rel=1e-5), (change, key)
        for key in (*Q_TERMS, *BA_TERMS):
            assert metrics[key] == pytest.approx(raw[key], rel=1e-6), (change, key)
        assert loss.item() == pytest.approx(sum(expected.values()), rel=1e-5), change


def _padded_batch() -> dict:
    batch = training_batch()
    batch["action_is_pad"][0, 30:] = True
    batch["action_is_pad"][2, 41:] = True
    # LeRobot fills the steps past an episode's end with its last action.
    for i, start in ((0, 30), (2, 41)):
        batch["action"][i, start:] = batch["action"][i, start - 1]
    return batch


def test_padded_action_steps_do_not_enter_the_path_regressions(stage1_dir):
    policy = perturb_paths(_stage2(stage1_dir))
    clean = _padded_batch()
    garbage = copy.deepcopy(clean)
    garbage["action"][clean["action_is_pad"]] = 1e3
    _, reference = _forward(policy, clean)
    _, metrics = _forward(policy, garbage)
    regressions = ("q_rec_student", "q_rec_teacher", *BA_TERMS)
    for key in regressions:
        assert metrics[key] == pytest.approx(reference[key], rel=1e-6), key
    # A valid step does count, in every regression.
    valid = copy.deepcopy(clean)
    valid["action"][1, 0] += 5.0
    _, metrics = _forward(policy, valid)
    for key in regressions:
        assert metrics[key] != pytest.approx(reference[key], rel=1e-6), key


def test_padded_action_steps_do_not_enter_the_geometry_term(stage1_dir):
    policy = perturb_paths(_stage2(stage1_dir))
    clean = _padded_batch()
    zero_filled = copy.deepcopy(clean)
    zero_filled["action"][clean["action_is_pad"]] = 0.0
    _, reference = _forward(policy, clean)
    _, metrics = _forward(policy, zero_filled)
    assert metrics["q_geom"] == pytest.approx(reference["q_geom"], rel=1e-6)


# Channel roles other than ARMDOG's, so a hard-coded [0:7] / [7:10] slice shows.
ARM, BASE, NEITHER = [0, 2, 4, 6, 8], [10, 11, 13], [1, 3, 5, 7, 9, 12]


def test_base_and_arm_heads_regress_their_configured_channels_from_their_own_factor(stage1_dir):
    policy = perturb_paths(_stage2(stage1_dir, arm_indices=ARM, base_indices=BASE))
    batch = training_batch()
    _, reference = _forward(policy, batch)

    def moved(metrics: dict[str, float]) -> set[str]:
        return {k for k in BA_TERMS if metrics[k] != pytest.approx(reference[k], rel=1e-6)}

    roles = ((ARM, {"ba_arm", "ba_cross_arm"}), (BASE, {"ba_base", "ba_cross_base"}), (NEITHER, set()))
    for channels, expected in roles:
        changed = copy.deepcopy(batch)
        changed["action"][:, :, channels] += 2.0
        assert moved(_forward(policy, changed)[1]) == expected, channels
    # z_base feeds the base head and the reversed arm head; z_arm the arm head and the reversed base head.
    factors = (("base_encoder", {"ba_base", "ba_cross_arm"}), ("arm_encoder", {"ba_arm", "ba_cross_base"}))
    for encoder, expected in factors:
        other = _stage2(stage1_dir, arm_indices=ARM, base_indices=BASE)
        other.load_state_dict(policy.state_dict())
        with torch.no_grad():
            for parameter in getattr(other.model.paths.base_arm, encoder).parameters():
                parameter.add_(0.5 * torch.randn_like(parameter))
        assert moved(_forward(other, batch)[1]) == expected, encoder


def test_ego_motion_reads_the_configured_base_channels_of_the_current_state(stage1_dir):
    policy = perturb_paths(_stage2(stage1_dir, arm_indices=ARM, base_indices=BASE))
    batch = training_batch()
    _, reference = _forward(policy, batch)
    future = copy.deepcopy(batch)
    future["observation.state"][:, 1:] += 3.0
    assert _forward(policy, future)[1] == reference  # training reads the current state only
    state = batch["observation.state"][:, 0]
    ego = policy.model.paths.ego
    others = state.clone()
    others[:, ARM + NEITHER] += 3.0
    torch.testing.assert_close(ego(others), ego(state), rtol=0, atol=0)
    for channel in BASE:
        moved = state.clone()
        moved[:, channel] += 1.0
        assert not torch.allclose(ego(moved), ego(state)), channel


def test_reversed_heads_read_the_other_factor_and_push_it_away():
    torch.manual_seed(0)
    factorization = BaseArmFactorization(
        context_dim=8, factor_dim=4, hidden_dim=16, head_hidden_dim=16, action_horizon=3,
        base_indices=[7, 8, 9], arm_indices=list(range(7)), context_scale=1.0, reversal_scale=2.0,
    )  # fmt: skip
    actions = torch.randn(BATCH, 3, 14)
    z_base, z_arm = torch.randn(BATCH, 4), torch.randn(BATCH, 4)
    _, reference = factorization.loss(z_base, z_arm, actions, None)
    for name, expected in (("base", {"ba_base", "ba_cross_arm"}), ("arm", {"ba_arm", "ba_cross_base"})):
        moved = (z_base + 1.0, z_arm) if name == "base" else (z_base, z_arm + 1.0)
        _, metrics = factorization.loss(*moved, actions, None)
        assert {k for k in BA_TERMS if metrics[k] != reference[k]} == expected, name

    # With the direct heads blind to their factor, each factor's gradient comes from the reversed
    # head alone: a descent step on the factor raises that head's loss, one on the head lowers it.
    with torch.no_grad():
        factorization.base_head[0].weight.zero_()
        factorization.arm_head[0].weight.zero_()

    def backward(scale: float) -> tuple[torch.Tensor, torch.Tensor, dict[str, float]]:
        factorization.reversal_scale = scale
        factorization.zero_grad()
        factors = z_base.clone().requires_grad_(True), z_arm.clone().requires_grad_(True)
        loss, metrics = factorization.loss(*factors, actions, None)
        loss.backward()
        return factors[0].grad, factors[1].grad, metrics

    unit_base, unit_arm, _ = backward(1.0)
    grad_base, grad_arm, before = backward(2.0)
    # The reversal scale multiplies the reversed gradient.
    torch.testing.assert_close(grad_base, 2.0 * unit_base)
    torch.testing.assert_close(grad_arm, 2.0 * unit_arm)
    step = 1e-2
    with torch.no_grad():
        _, factors_stepped = factorization.loss(z_base - step * grad_base, z_arm - step * grad_arm, actions, None)
        for head in (factorization.cross_base_head, factorization.cross_arm_head):
            for parameter in head.parameters():
                parameter.sub_(step * parameter.grad)
        _, heads_stepped = factorization.loss(z_base, z_arm, actions, None)
    for key in ("ba_cross_base", "ba_cross_arm"):
        assert factors_stepped[key] > before[key], key
        assert heads_stepped[key] < before[key], key


@pytest.mark.parametrize(
    ("flag", "path", "terms"),
    [
        ("use_adapters", "adapters", ()),
        ("use_future_bottleneck", "future", ("loss_q", *Q_TERMS)),
        ("use_base_arm", "base_arm", ("loss_disent", *BA_TERMS)),
        ("use_ego_motion", "ego", ()),
    ],
)
def test_each_path_switches_off_alone(stage1_dir, tmp_path, flag, path, terms):
    policy = _stage2(stage1_dir, **{flag: False})
    assert {name for name, _ in policy.model.paths.named_children()} == set(PATHS) - {path}
    built = {k.split(".")[2] for k in policy.state_dict() if k.startswith("model.paths.")}
    assert built == set(PATHS) - {path}
    assert {id(p) for p in policy.get_optim_params()} == {id(p) for p in policy.model.paths.parameters()}
    loss, metrics = _forward(policy, training_batch())
    all_terms = {"loss_video", "loss_action", "loss_q", "loss_disent", *Q_TERMS, *BA_TERMS}
    assert set(metrics) == all_terms - set(terms)
    loss.backward()
    for name in set(PATHS) - {path}:
        module = getattr(policy.model.paths, name)
        assert any(p.grad is not None and p.grad.any() for p in module.parameters()), name
    policy.save_pretrained(tmp_path / "s2")
    reloaded = DecowamPolicy.from_pretrained(tmp_path / "s2")
    assert reloaded.state_dict().keys() == policy.state_dict().keys()
