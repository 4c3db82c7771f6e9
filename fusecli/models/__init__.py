"""The model library of lecture 5: sampling, rotations, motion and sensor models, registry.

Import ``fusecli.models.registry`` for ``MODELS`` / ``create_model``; the interface the
filters use is documented in ``fusecli.models.base``. This package imports nothing from
``filters``, ``io`` or ``cli``.
"""
