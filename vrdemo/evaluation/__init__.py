"""Evaluation: the paper's test protocol, over seeds, and videos of evaluated scenes."""
