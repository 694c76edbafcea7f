"""``burden bench``: what accuracy costs in time, and the speed and memory targets."""
