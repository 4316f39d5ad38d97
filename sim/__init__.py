"""Simulator: pymunk world, simulated Dynamixels, human-motion sources, camera renderer."""
