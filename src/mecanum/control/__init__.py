"""The paper's control system: the digital velocity servo inside an outer position loop."""
