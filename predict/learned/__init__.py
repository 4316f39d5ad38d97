"""Learned window models: windows over a feature history, the one-file model format with the
linear floor, and the PyTorch models (torch is imported only when a learned kind is used)."""
