"""A shape's outputs never depend on the shapes batched with it: bit for bit, in evaluation mode
(at the service's sizes: per-shape layers row by row, per-point layers on >= 1024 rows)."""
import torch
from omegaconf import OmegaConf

from priors.build import build_diffusion, build_orientation, build_shape_prior
from priors.per_shape_linear import PerShapeLinear, linear_per_row


def _clouds(b=12, n=300, seed=0):
    g = torch.Generator().manual_seed(seed)
    x = torch.rand(b, n, 3, generator=g) - 0.5
    valid = torch.ones(b, n, dtype=torch.bool)
    valid[:, n - 40:] = False
    return x, valid


def test_linear_per_row_is_the_batch_of_one_and_trains():
    lin = PerShapeLinear(128, 128)
    x = torch.randn(25, 128, requires_grad=True)
    out = lin(x)
    for i in (0, 7, 24):
        assert torch.equal(out[i:i + 1], torch.nn.functional.linear(x[i:i + 1], lin.weight, lin.bias))
    assert torch.allclose(out, torch.nn.functional.linear(x, lin.weight, lin.bias), atol=1e-5)
    out.sum().backward()
    assert lin.weight.grad is not None and x.grad is not None
    # the same parameters as nn.Linear: checkpoints of either load into the other
    assert set(lin.state_dict()) == set(torch.nn.Linear(128, 128).state_dict())
    assert linear_per_row(torch.randn(3, 4, 128), lin.weight).shape == (3, 4, 128)  # other shapes: plain
    # repeated rows (a ragged grid call: each shape's latent once per query) are computed once
    copies = x.detach()[torch.tensor([0, 0, 0, 3, 3, 1, 0, 0])]
    assert torch.equal(lin(copies), out.detach()[torch.tensor([0, 0, 0, 3, 3, 1, 0, 0])])


@torch.no_grad()
def test_networks_give_each_row_its_batch_of_one_bits(smoke_cfg):
    p = OmegaConf.merge(smoke_cfg.prior, {"latent_norm": "batch"})
    torch.manual_seed(0)
    f_r, f_g, diff = build_orientation(p).eval(), build_shape_prior(p).eval(), build_diffusion(p).eval()
    f_g.mu_norm.running_mean.uniform_(-0.1, 0.1)       # non-trivial statistics: a tiny scale
    f_g.mu_norm.running_var.uniform_(1e-6, 1e-5)       # amplifies any rounding difference
    x, valid = _clouds()
    angles, z = f_r(x, valid), f_g.latent(x, valid)
    cond = f_g.sdf_condition(z)
    queries = torch.rand(len(x), 1024, 3) - 0.5   # per-point layers: M = B x 1024 rows, or 1024 alone
    sdf = f_g.sdf(z, queries)
    noise = torch.randn(len(x), int(p.latent_dim))
    sample = diff.sample(x, steps=3, valid=valid, noise=noise)
    for i in (0, 5, 11):
        one = slice(i, i + 1)
        assert torch.equal(angles[one], f_r(x[one], valid[one]))
        assert torch.equal(z[one], f_g.latent(x[one], valid[one]))
        assert torch.equal(cond[one], f_g.sdf_condition(z[one]))
        assert torch.equal(sdf[one], f_g.sdf(z[one], queries[one]))
        assert torch.equal(sample[one], diff.sample(x[one], steps=3, valid=valid[one], noise=noise[one]))
