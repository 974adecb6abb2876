# PointNet actor-critic: shared per-point MLP, max-pool, trunk.
kind: pointnet
point_mlp: [128, 256]
