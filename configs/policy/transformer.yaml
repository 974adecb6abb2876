# Mask3D-like decoder: learned queries cross-attend to container points (+ positional encoding).
kind: transformer
n_queries: 32
n_heads: 8
ffn_dim: 256
n_layers: 1
