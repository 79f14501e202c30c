"""modal_jump: nonlinear eigenmodes and modal matching for series-elastic legged robots."""
