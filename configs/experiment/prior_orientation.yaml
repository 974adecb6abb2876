# f_R fine-tuned with our option prior.orientation.symmetric_loss, in progress (not shipped;
# docs/measurements/stage1.md, session of 2026-12-18 (3rd)). It starts from `fr-cut05`'s f_R
# (the quick 3x prior's f_R, tests/fixtures/quick_prior.pt, fine-tuned 14000 iterations on the quick
# clutter with cuts and the paper's loss; weights/fr-cut05.prior.pt). The run fr-sym trained its
# first 5750 iterations without the weight average (ema_decay 0).
#   python -m src.train prior experiment=prior_orientation run.name=fr-sym
extends: quick
data:
  objects:
    clutter: {p_cut: 0.5}
prior:
  init_from: weights/fr-cut05.prior.pt
  init_networks: [orientation]
  stages: [orientation]
  orientation: {symmetric_loss: true, iterations: 30000}
  ema_decay: 0.999
  validation: {every: 500, objects_per_class: 10, non_objects_per_kind: 20}
