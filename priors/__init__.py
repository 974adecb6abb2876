"""Stage 1: the object-centric network — orientation estimator f_R and generative SDF prior f_G."""
