"""Learned window models: windows over a feature history, the one-file model format with the
linear floor, and the PyTorch models (predict.learned.torch_models, which imports torch:
imported only when a learned kind is fitted or run).
Names are imported from their modules on first use (`clikit.lazy.lazy_exports`)."""

from clikit.lazy import lazy_exports

_HOMES = {
    "KINDS": "predict.learned.windows",
    "LEARNED_KINDS": "predict.learned.windows",
    "FeatureMismatch": "predict.learned.windows",
    "LearnedUnavailable": "predict.learned.windows",
    "Scaling": "predict.learned.windows",
    "chrono_split": "predict.learned.windows",
    "require_torch": "predict.learned.windows",
    "windows": "predict.learned.windows",
    "WindowData": "predict.learned.model_file",
    "WindowModel": "predict.learned.model_file",
    "fit_linear": "predict.learned.model_file",
    "fit_window_model": "predict.learned.model_file",
}
__all__ = sorted(_HOMES)
__getattr__, __dir__ = lazy_exports(__name__, _HOMES)
