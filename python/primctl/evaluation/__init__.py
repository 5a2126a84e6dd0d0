"""Evaluation against ground truth: boundary and labelling scores, the ground-truth files, and the baselines."""
