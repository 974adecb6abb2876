# Ablation (Table 4 row 1): deterministic latent, no KL term.
kind: ae
kl_weight: 0.0
