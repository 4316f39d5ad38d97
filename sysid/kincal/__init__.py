"""Robot kinematic calibration (seeds 002 and 001, docs/reference.md §9): DH chains with an
analytic error Jacobian, Levenberg-Marquardt calibration with identifiability and covariance,
Monte Carlo error propagation, configuration->error forests and feedforward compensation."""
