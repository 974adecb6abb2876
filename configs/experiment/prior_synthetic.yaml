# A stage-1 recipe on the quick networks and data (verdict AUC 0.711).
#
# A stage-1 recipe with the quick networks and data (verdict AUC 0.711; docs/stage1.md):
# f_G fine-tuned from the quick configuration's 3x-trained prior (tests/fixtures/quick_prior.pt) with
# three of our options and a 100x stronger KL than quick's, for 1500 iterations.
extends: quick
data:
  objects:
    clutter: {p_cut: 0.5}          # completion: f_G sees one side of a vertical cut, its target is the whole shape
prior:
  init_from: tests/fixtures/quick_prior.pt
  stages: [generative]             # f_R is the starting prior's (10000 iterations)
  clutter_warmup: 0                # the starting prior is trained: no schedules
  kl_warmup: 0
  negatives: {p: 0.2}              # room structure alone decodes to no surface
  sdf_loss: {balance_sign: true}   # thin parts keep a negative inside
  kl_weight: 1.0e-3                # the posterior's noise narrows what the decoder can draw (quick: 1e-5)
  iterations: 8000
  validation: {every: 250, objects_per_class: 10, non_objects_per_kind: 10}
