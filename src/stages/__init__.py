"""One module per stage loop: data, prior, rl (with its rollout helpers), seg, joint, and the pipeline over them."""
