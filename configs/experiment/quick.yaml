# A meaningful run on 2 CPU cores: fewer and smaller samples and networks, shorter budgets. It also
# turns on these options beside the paper (each documented where it is defined):
#   prior.pretrained (the shipped prior), prior.decoder.fourier_frequencies and latent_scale,
#   prior.latent_norm, prior.logvar_init, prior.kl_warmup, prior.clutter_warmup (for a prior it trains),
#   seg.head.mask_position, seg.schedule=onecycle.
data:
  objects:
    per_class: {train: 100, val: 20, test: 40}
    n_surface: 20000
    n_near: 10000
    n_uniform: 10000
    mesh_resolution: 64
  scenes: {train: 200, val: 20, test: 50}
prior:
  pretrained: weights/prior_synthetic.pt   # the pipeline evaluates the shipped prior (weights/README.md); null trains one
  # two levels: measured here, a third level of 8 centroids stops f_R from learning in this budget
  encoder: {n_points: 512, sa_npoints: [128, 32], sa_radii: [0.1, 0.2], sa_nsample: [16, 16], sa_widths: [64, 128], out_dim: 128}
  orientation: {iterations: 2500}
  # f_G on this budget (measured, see issue 3): with full clutter from the first step and the
  # VAE's initial sigma ~1, the encoder's z collapses to one vector for every shape and f_G stays at
  # the mean-shape SDF; on clean inputs with a near-deterministic z it starts to learn after ~200 steps.
  # With the schedule below the SDF L1 fell to 0.024 by step 400, then drifted back towards the
  # mean-shape 0.029 as KL and clutter ramped in: still short of the issue's targets.
  decoder: {width: 128, n_blocks: 3, fourier_frequencies: 4, latent_scale: 0.1}
  latent_norm: batch       # mu standardised over the batch: the encoder's z differs across shapes from step 1
  sdf_loss: {n_queries: 1000}
  lr: 1.0e-3
  kl_weight: 1.0e-5        # with 1e-4 the posterior collapsed; 1e-5 gave the first surfaces (results/priors/quick-vae-kl5)
  logvar_init: -9.0        # sigma ~0.01 at start (PyTorch's init gives ~1, drowning z)
  kl_warmup: 1500          # KL weight 0 for 375 steps, full (1e-4) at 1500
  clutter_warmup: 1500     # clean inputs for 375 steps, full clutter at 1500
  iterations: 4000
  checkpoint_every: 250
  diffusion: {iterations: 1500, denoiser_width: 256}
seg:
  # 10 cm voxels (objects are unit-size here), two decoder layers, xyz encoding in the mask
  # features. GT runs, AP50 on the test rooms: 5 cm, one layer, 4 epochs: 3 (20 rooms); 10 cm, two
  # layers, 8 epochs: 47 (20 rooms); the same, 24 epochs: 51.2 (50 rooms); + mask_position: 76.0
  backbone: {voxel_size: 0.1, widths: [16, 32, 64, 64], out_dim: 64}
  head: {hidden_dim: 64, n_heads: 4, ffn_dim: 256, n_layers: 2, max_attention_points: 1024, mask_position: true}
  lr: 1.0e-3
  schedule: onecycle
  batch_size: 4
  epochs: 24
policy: {n_points: 512, feature_dim: 64, trunk_hidden: 128}   # half the paper's container sample, narrower projections
rl:
  n_agents: 10             # the authors' setting for the synthetic rooms
  iterations: 150          # training rooms visited (~13 s each with the quick prior on one core: bench_rl)
