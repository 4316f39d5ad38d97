"""Learned window models: windows over a feature history, the one-file model format with the
linear floor, and the PyTorch models (predict.learned.torch_models, which imports torch:
imported only when a learned kind is fitted or run).
Names are imported from their modules on first use (`clikit.lazy.lazy_exports`)."""

from clikit.lazy import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    "predict.learned.window_data": ("chrono_split", "FeatureMismatch", "KINDS", "LEARNED_KINDS",
                                "LearnedUnavailable", "require_torch", "Scaling", "windows"),
    "predict.learned.model_file": ("fit_linear", "fit_window_model", "WindowData", "WindowModel"),
})
