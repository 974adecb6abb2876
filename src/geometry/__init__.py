"""Point and shape geometry shared by every layer: farthest point sampling and ball query, connected
pieces, marching cubes and the Chamfer distance."""
