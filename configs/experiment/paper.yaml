# Paper sizes: nothing is shrunk.
{}
