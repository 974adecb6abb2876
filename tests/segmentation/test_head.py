"""Mask3D head, Hungarian matcher, set criterion and post-processing."""
import itertools
from pathlib import Path

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from omegaconf import OmegaConf

from segmentation.build import build_criterion, build_model
from segmentation.criterion import SetCriterion
from segmentation import mask3d_head
from segmentation.mask3d_head import Mask3DHead
from segmentation.matcher import hungarian_match, match_cost
from segmentation.postprocess import postprocess
from src.core.errors import GrabsError

SEG_CFG = Path(__file__).resolve().parents[2] / "configs" / "seg" / "mask3d.yaml"
BIG = 20.0  # a "confident" logit: sigmoid/softmax errors ~ e^-20


def small_head(**kw):
    args = dict(hidden_dim=32, n_queries=6, n_heads=4, ffn_dim=64, n_layers=2, max_attention_points=128)
    args.update(kw)
    return Mask3DHead(16, **args)


def scenes(sizes, seed=0):
    g = torch.Generator().manual_seed(seed)
    return ([torch.randn(n, 16, generator=g) for n in sizes], [torch.rand(n, 3, generator=g) * 4 for n in sizes])


# ---------------------------------------------------------------- head

@pytest.mark.parametrize("query_init", ["learned", "fps"])
def test_head_shapes_on_ragged_batch(query_init):
    torch.manual_seed(0)
    head = small_head(query_init=query_init)
    sizes = [300, 40, 1000]  # below and above max_attention_points (128): padded key sets
    out = head(*scenes(sizes))
    assert out["class_logits"].shape == (3, 6, 2)
    assert [m.shape for m in out["mask_logits"]] == [(6, n) for n in sizes]
    assert len(out["aux"]) == 2  # before layer 1 and after layer 1; the final is after layer 2
    for aux in out["aux"]:
        assert aux["class_logits"].shape == (3, 6, 2)
        assert [m.shape for m in aux["mask_logits"]] == [(6, n) for n in sizes]
        assert "aux" not in aux


def test_head_eval_is_deterministic_and_translation_invariant():
    torch.manual_seed(0)
    head = small_head().eval()
    feats, xyz = scenes([500, 300])
    with torch.no_grad():
        a, b = head(feats, xyz), head(feats, xyz)
        c = head(feats, [p + torch.tensor([10.0, -3.0, 1.0]) for p in xyz])  # scenes are box-normalised
    for x, y, z in zip(a["mask_logits"], b["mask_logits"], c["mask_logits"]):
        assert torch.equal(x, y)
        torch.testing.assert_close(x, z, atol=1e-4, rtol=1e-4)


@pytest.mark.parametrize("query_init,mask_position", [("learned", False), ("fps", False), ("learned", True)])
def test_gradients_reach_all_parameters(query_init, mask_position):
    torch.manual_seed(0)
    head = small_head(query_init=query_init, n_layers=1, mask_position=mask_position).train()
    out = head(*scenes([200, 150]))
    total = sum(o["class_logits"].sum() + sum(m.sum() for m in o["mask_logits"]) for o in [out] + out["aux"])
    total.backward()
    for name, p in head.named_parameters():
        assert p.grad is not None and p.grad.abs().sum() > 0, name


def test_fps_queries_with_fewer_points_than_queries():
    head = small_head(query_init="fps", n_queries=8)
    out = head(*scenes([5, 30]))
    assert [m.shape for m in out["mask_logits"]] == [(8, 5), (8, 30)]
    assert torch.isfinite(out["class_logits"]).all()


def test_head_rejects_bad_input():
    head = small_head()
    with pytest.raises(GrabsError):
        head([torch.randn(10, 16)], [torch.randn(9, 3)])
    with pytest.raises(GrabsError):
        Mask3DHead(16, query_init="random")


def test_from_config_reads_project_config():
    from src.core.config import load_config

    for data, n_queries in (("synthetic", 10), ("scannet", 50)):  # seg.head.n_queries: null = the dataset's
        cfg = load_config([f"data={data}"])
        head = build_model(cfg.seg, cfg.data).head
        assert head.n_queries == n_queries and len(head.layers) == 1
    cfg = OmegaConf.load(SEG_CFG)
    crit = build_criterion(cfg.loss)
    assert (crit.class_weight, crit.bce_weight, crit.dice_weight, crit.no_object_weight) == (2.0, 5.0, 2.0, 0.1)


# ---------------------------------------------------------------- matcher

def naive_cost(cls, masks, tgt, cw=2.0, bw=5.0, dw=2.0):
    q, t = masks.shape[0], tgt.shape[0]
    cost = torch.zeros(q, t)
    for i in range(q):
        p = masks[i].sigmoid()
        for j in range(t):
            y = tgt[j].float()
            bce = F.binary_cross_entropy_with_logits(masks[i], y)
            dice = 1 - (2 * (p * y).sum() + 1) / (p.sum() + y.sum() + 1)
            cost[i, j] = -cw * cls[i].softmax(-1)[0] + bw * bce + dw * dice
    return cost


def brute_force(cost):
    """Minimum total cost over all injective assignments of min(Q, T) pairs, and that assignment."""
    q, t = cost.shape
    best, pairs = float("inf"), set()
    if q >= t:
        options = ((perm, range(t)) for perm in itertools.permutations(range(q), t))
    else:
        options = ((range(q), perm) for perm in itertools.permutations(range(t), q))
    for rows, cols in options:
        c = sum(float(cost[r, k]) for r, k in zip(rows, cols))
        if c < best:
            best, pairs = c, set(zip(rows, cols))
    return best, pairs


def test_matcher_equals_brute_force():
    g = torch.Generator().manual_seed(0)
    cases = [(q, t, rep) for q in range(1, 6) for t in range(5) for rep in range(5)]  # T = 0 and T > Q too
    for q, t, rep in cases:
        n = 8 + 3 * rep
        cls = torch.randn(q, 2, generator=g) * 2
        masks = torch.randn(q, n, generator=g) * 3
        tgt = torch.rand(t, n, generator=g) > 0.5
        cost = match_cost(cls, masks, tgt)
        torch.testing.assert_close(cost, naive_cost(cls, masks, tgt), atol=1e-5, rtol=1e-5)
        pi, ti = hungarian_match(cls, masks, tgt)
        assert pi.dtype == ti.dtype == torch.long and len(pi) == len(ti) == min(q, t)
        if t == 0:
            continue
        best, pairs = brute_force(cost)
        assert float(cost[pi, ti].sum()) == pytest.approx(best, abs=1e-5)
        assert set(zip(pi.tolist(), ti.tolist())) == pairs


def test_matcher_point_subset_and_bad_shapes():
    cls, masks, tgt = torch.randn(4, 2), torch.randn(4, 500), torch.rand(3, 500) > 0.5
    pi, ti = hungarian_match(cls, masks, tgt, num_points=50, generator=torch.Generator().manual_seed(1))
    assert len(set(pi.tolist())) == len(set(ti.tolist())) == 3
    with pytest.raises(GrabsError):
        hungarian_match(cls, masks, torch.zeros(3, 499, dtype=torch.bool))


# ---------------------------------------------------------------- criterion

def perfect_outputs(targets, q, assign):
    """Head-like outputs: query assign[i][j] predicts target j of scene i exactly, others no-object."""
    cls, masks = torch.zeros(len(targets), q, 2), []
    cls[..., 0], cls[..., 1] = -BIG, BIG
    for i, tgt in enumerate(targets):
        m = torch.full((q, tgt.shape[1]), -BIG)
        for j, k in enumerate(assign[i]):
            m[k] = torch.where(tgt[j], BIG, -BIG)
            cls[i, k] = torch.tensor([BIG, -BIG])
        masks.append(m)
    stage = {"class_logits": cls, "mask_logits": masks}
    return {**stage, "aux": [{"class_logits": cls.clone(), "mask_logits": [m.clone() for m in masks]}]}


def two_scene_targets():
    g = torch.Generator().manual_seed(3)
    lab = torch.randint(0, 4, (300,), generator=g)  # 3 objects + background
    return [torch.stack([lab == k for k in (1, 2, 3)]), torch.zeros(0, 120, dtype=torch.bool)]


def test_criterion_near_zero_for_perfect_predictions():
    targets = two_scene_targets()
    losses = SetCriterion()(perfect_outputs(targets, 5, [[4, 0, 2], []]), targets)
    expected = {"loss", "loss_ce", "loss_bce", "loss_dice", "loss_ce_aux0", "loss_bce_aux0", "loss_dice_aux0"}
    assert set(losses) == expected
    for k, v in losses.items():
        assert v.ndim == 0 and float(v) < 1e-3, k


def test_criterion_large_for_wrong_predictions():
    targets = two_scene_targets()
    crit = SetCriterion()
    wrong_masks = perfect_outputs(targets, 5, [[4, 0, 2], []])
    for m in wrong_masks["mask_logits"] + wrong_masks["aux"][0]["mask_logits"]:
        m.neg_()  # every mask inverted
    wrong_class = perfect_outputs(targets, 5, [[4, 0, 2], []])
    wrong_class["class_logits"].neg_()
    wrong_class["aux"][0]["class_logits"].neg_()
    a, b = crit(wrong_masks, targets), crit(wrong_class, targets)
    assert float(a["loss_bce"]) > 1 and float(a["loss_dice"]) > 0.3 and float(a["loss"]) > 5
    assert float(b["loss_ce"]) > 1 and float(b["loss_bce"]) < 1e-3


def test_criterion_gradient_flows_and_handles_empty_and_excess_targets():
    torch.manual_seed(0)
    head = small_head(n_queries=3, n_layers=1)
    feats, xyz = scenes([200, 150, 100])
    g = torch.Generator().manual_seed(0)
    targets = [torch.rand(5, 200, generator=g) > 0.7,  # T > Q: only 3 get matched
               torch.zeros(0, 150, dtype=torch.bool),
               torch.rand(2, 100, generator=g) > 0.5]
    losses = SetCriterion()(head(feats, xyz), targets)
    assert torch.isfinite(losses["loss"])
    losses["loss"].backward()
    for name, p in head.named_parameters():
        assert p.grad is not None and torch.isfinite(p.grad).all(), name
    assert head.class_head.weight.grad.abs().sum() > 0 and head.mask_feats[0].weight.grad.abs().sum() > 0
    # a batch with no targets at all: CE only, still differentiable
    head.zero_grad()
    empty = SetCriterion()(head(feats, xyz), [torch.zeros(0, n, dtype=torch.bool) for n in (200, 150, 100)])
    assert float(empty["loss_bce"].detach()) == 0 and float(empty["loss_dice"].detach()) == 0
    empty["loss"].backward()
    assert head.class_head.weight.grad.abs().sum() > 0


def test_head_and_criterion_overfit_one_scene():
    torch.manual_seed(0)
    head = small_head(n_queries=4, n_layers=1)
    feats, xyz = scenes([200])
    targets = [torch.stack([xyz[0][:, 0] < 1.5, xyz[0][:, 0] > 2.5])]
    crit, opt = SetCriterion(), torch.optim.AdamW(head.parameters(), lr=3e-3)
    first = None
    for _ in range(150):
        loss = crit(head(feats, xyz), targets)["loss"]
        first = first if first is not None else float(loss.detach())
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert float(loss.detach()) < 0.2 * first
    with torch.no_grad():
        out = head.eval()(feats, xyz)
    masks, scores = postprocess(out["class_logits"][0], out["mask_logits"][0], min_points=10)
    assert len(masks) == 2
    ious = (masks[:, None] & targets[0][None]).sum(-1) / (masks[:, None] | targets[0][None]).sum(-1)
    assert ious.max(1).values.min() > 0.9


# ---------------------------------------------------------------- postprocess

def test_postprocess_filters_and_orders():
    n = 200
    cls = torch.tensor([[3.0, 0.0], [2.0, 0.0], [0.0, 3.0], [4.0, 0.0], [1.0, 0.0]])
    masks = torch.full((5, n), -5.0)
    masks[0, :150] = 1.0     # object, 150 points, moderate confidence
    masks[1, :120] = 5.0     # object, 120 points, confident
    masks[2, :180] = 5.0     # no-object: dropped however good its mask
    masks[3, :99] = 5.0      # 99 points: below min_points
    masks[4, 50:150] = 5.0   # exactly 100 points: kept (>= min_points)
    out_masks, scores = postprocess(cls, masks, mask_threshold=0.5, min_points=100)
    assert out_masks.shape == (3, n) and out_masks.dtype == torch.bool and scores.shape == (3,)
    assert torch.all(scores[:-1] >= scores[1:])
    assert sorted(int(m.sum()) for m in out_masks) == [100, 120, 150]
    p_obj = cls.softmax(-1)[:, 0]
    expected = sorted([float(torch.sigmoid(torch.tensor(1.0)) * p_obj[0]),
                       float(torch.sigmoid(torch.tensor(5.0)) * p_obj[1]),
                       float(torch.sigmoid(torch.tensor(5.0)) * p_obj[4])], reverse=True)
    torch.testing.assert_close(scores, torch.tensor(expected))
    # min_points = 0 keeps query 3 but never an empty mask
    masks[0] = -5.0
    out_masks, scores = postprocess(cls, masks, min_points=0)
    assert sorted(int(m.sum()) for m in out_masks) == [99, 100, 120]


def test_postprocess_nms_drops_only_the_worse_of_overlapping_masks():
    """seg.inference.nms_iou: a mask overlapping a better-scoring one above the IoU is dropped; a
    disjoint one stays; None (the paper) keeps all."""
    cls = torch.tensor([[4.0, 0.0], [2.0, 0.0], [3.0, 0.0]])
    masks = torch.full((3, 300), -5.0)
    masks[0, :100] = 5.0      # best
    masks[1, 10:110] = 5.0    # IoU 90/110 = 0.82 with query 0, worse score: a duplicate
    masks[2, 200:300] = 5.0   # disjoint
    kept, scores = postprocess(cls, masks, min_points=0, nms_iou=0.5)
    assert [int(m.nonzero()[0]) for m in kept] == [0, 200] and torch.all(scores[:-1] >= scores[1:])
    assert len(postprocess(cls, masks, min_points=0, nms_iou=0.9)[0]) == 3    # 0.82 < 0.9: kept
    assert len(postprocess(cls, masks, min_points=0)[0]) == 3


def test_postprocess_piece_filter_splits_each_mask_into_its_pieces():
    """seg.inference.piece_gap: a mask covering an object and a neighbour standing apart becomes one
    mask per piece, each scored on its own points; a one-piece mask is unchanged; pieces under
    min_points are dropped; the filter needs the scene's points."""
    rng = np.random.default_rng(0)
    big = rng.uniform(0, 0.5, (200, 3))                      # two blobs 1 m apart, ~0.04 m spacing
    small = rng.uniform(0, 0.3, (60, 3)) + [1.5, 0.0, 0.0]
    points = torch.from_numpy(np.concatenate([big, small])).float()
    cls = torch.tensor([[4.0, 0.0], [3.0, 0.0]])
    logits = torch.full((2, 260), -5.0)
    logits[0, :200], logits[0, 200:] = 5.0, 1.0              # bleeds over both blobs, surer of the big one
    logits[1, :200] = 5.0                                   # the big blob alone
    plain, _ = postprocess(cls, logits, min_points=0)
    assert sorted(int(m.sum()) for m in plain) == [200, 260]
    split, scores = postprocess(cls, logits, min_points=0, points=points, piece_gap=3.0)
    sizes = sorted(int(m.sum()) for m in split)
    assert sizes == [60, 200, 200] and torch.all(scores[:-1] >= scores[1:])
    assert int(split[-1].sum()) == 60 and not split[-1, :200].any()   # the unsure piece scores lowest
    assert all(torch.equal(m, logits[1] > 0) for m in split if m.sum() == 200)
    assert len(postprocess(cls, logits, min_points=100, points=points, piece_gap=3.0)[0]) == 2
    assert len(postprocess(cls, logits, min_points=0, points=points, piece_gap=3.0, nms_iou=0.5)[0]) == 2
    with pytest.raises(GrabsError, match="piece filter needs the scene's points"):
        postprocess(cls, logits, piece_gap=3.0)
    from src.geometry.pieces import mask_pieces
    assert mask_pieces(points.numpy(), np.zeros(260, bool), 3.0).shape == (0, 260)
    assert len(mask_pieces(points.numpy(), np.ones(260, bool), 3.0)) == 2
    assert len(mask_pieces(points.numpy(), np.ones(260, bool), 3.0, min_share=0.3)) == 1   # 60 of 260 < 30%


def test_postprocess_empty():
    masks, scores = postprocess(torch.tensor([[0.0, 2.0]] * 3), torch.randn(3, 50))
    assert masks.shape == (0, 50) and masks.dtype == torch.bool and scores.shape == (0,)


def test_model_takes_nms_from_config_and_old_bundles_keep_the_paper_postprocessing():
    from src.core.config import load_config

    cfg = load_config(["experiment=smoke", "seg.inference.nms_iou=0.5"])
    assert build_model(cfg.seg, cfg.data).nms_iou == 0.5
    old = OmegaConf.to_container(cfg.seg)
    del old["inference"]["nms_iou"]                 # a bundle's seg config from before the option
    del old["inference"]["piece_gap"]
    assert build_model(OmegaConf.create(old), cfg.data).nms_iou is None
    assert build_model(OmegaConf.create(old), cfg.data).piece_gap is None
    assert build_model(load_config(["experiment=smoke", "seg.inference.piece_gap=3"]).seg, cfg.data).piece_gap == 3.0
    assert build_model(load_config(["experiment=smoke", "seg.inference.mask_threshold=0.2"]).seg, cfg.data).mask_threshold == 0.2
    # a bundle's own seg config (not read through load_config's ranges) is checked when it is built
    seg = OmegaConf.to_container(cfg.seg)
    with pytest.raises(GrabsError, match="piece_gap must be > 1"):
        build_model(OmegaConf.create({**seg, "inference": {**seg["inference"], "piece_gap": 0.5}}), cfg.data)
    for bad in (0.0, 1.5, None):
        with pytest.raises(GrabsError, match="mask_threshold must be a probability"):
            build_model(OmegaConf.create({**seg, "inference": {**seg["inference"], "mask_threshold": bad}}), cfg.data)


@pytest.mark.parametrize("masked_attention,chunk", [(True, 262144), (False, 262144), (True, 37)])
def test_inference_mode_gives_the_last_stage_alone_with_the_same_logits(monkeypatch, masked_attention, chunk):
    """Under inference_mode the earlier stages are predicted on the attended subsets only and the last
    over every point in chunks: it is the last stage of the full forward, and no `aux` comes back."""
    monkeypatch.setattr(mask3d_head, "POINT_CHUNK", chunk)
    torch.manual_seed(0)
    head = small_head(masked_attention=masked_attention, mask_position=True).eval()
    feats, xyz = scenes([500, 90])
    with torch.no_grad():
        full = head(feats, xyz)
    with torch.inference_mode():
        fast = head(feats, xyz)
    assert "aux" not in fast and len(full["aux"]) == 2
    torch.testing.assert_close(fast["class_logits"], full["class_logits"], atol=1e-5, rtol=1e-5)
    for a, b in zip(fast["mask_logits"], full["mask_logits"]):
        torch.testing.assert_close(a, b, atol=1e-5, rtol=1e-5)


def test_equal_masks_split_into_the_same_pieces():
    """A poor model's masks are often equal: each is split once, and every copy keeps its pieces."""
    g = torch.Generator().manual_seed(0)
    points = torch.cat([torch.rand(300, 3, generator=g), torch.rand(300, 3, generator=g) + 5.0])  # two blobs
    cls = torch.tensor([[BIG, -BIG]] * 3)
    logits = torch.full((3, 600), BIG)
    logits[2, :300] = -BIG                                     # the third: the second blob alone
    masks, scores = postprocess(cls, logits, min_points=10, points=points, piece_gap=3.0)
    assert masks.shape == (5, 600)                             # 2 + 2 pieces of the equal masks, 1 of the third
    assert sorted(int(m.sum()) for m in masks) == [300] * 5
