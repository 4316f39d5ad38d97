"""The control core: the loop over the interfaces (`stabilizer.interfaces`), its Table-4
metrics, fault injection, the choice of the base predictor, and the lag-aware goal shapers
(`--preview`, `--mpc`)."""
